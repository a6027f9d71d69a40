"""``python -m pyco.export MODEL.mo [-o OUT_DIR] [--model NAME] [--solver dopri5[:tol] | rk4[:substeps]]``: build an FMU from Modelica."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from . import ExportError, UnsupportedModelError, export_fmu, parse_solver
from ..arguments import Parser


def main(argv: list[str] | None = None) -> int:
    parser = Parser(prog="python -m pyco.export", description=__doc__)
    parser.add_argument("modelica_file", type=Path, nargs="+", help="one or more .mo files, one model each")
    parser.add_argument("-o", "--output-dir", type=Path, default=Path("fmus"), help="where the .fmu files go")
    parser.add_argument("--model", help="model name inside the file (default: the file's stem; one file only)")
    parser.add_argument("--solver", default="dopri5",
                        help="integrator inside fmi2DoStep: dopri5[:tol] (adaptive, default: the model's "
                             "experiment tolerance) or rk4[:substeps] (fixed step, default 1 substep per "
                             "communication step); see docs/solver.md")
    args = parser.parse_args(argv)
    if args.model and len(args.modelica_file) > 1:
        parser.error("--model needs exactly one file")
    try:
        solver = parse_solver(args.solver)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    for mo in args.modelica_file:
        name = args.model or mo.stem
        try:
            result = export_fmu(mo, args.output_dir / f"{name}.fmu", model=name, solver=solver)
        except (UnsupportedModelError, FileNotFoundError, IsADirectoryError, UnicodeDecodeError) as exc:
            # bad input: one line, exit status 2
            print(f"error: {mo}: {str(exc).splitlines()[0] if str(exc) else type(exc).__name__}", file=sys.stderr)
            return 2
        except ExportError as exc:
            print(f"error: {mo}: {exc}", file=sys.stderr)
            return 1
        except Exception as exc:  # noqa: BLE001 -- never a traceback for any input
            print(f"error: {mo}: internal error in pyco.export ({type(exc).__name__}: {exc}); "
                  "please report it with the model, or build the FMU with OpenModelica (`make fmu-omc`)",
                  file=sys.stderr)
            return 1
        print(f"{result.path}  {result.guid}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
