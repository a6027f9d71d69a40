"""The integrator inside an exported FMU's ``fmi2DoStep``: DOPRI5 (default) or fixed-step RK4.

``--solver dopri5[:tol]`` keeps the adaptive Dormand-Prince 5(4) of ``c/fmu.c``, optionally at a
tolerance other than the model's ``experiment(Tolerance=...)``. ``--solver rk4[:substeps]`` builds
``c/fmu_rk4.c``, which includes ``fmu.c`` unchanged and replaces its ``fmi2DoStep`` with classic
fourth-order Runge-Kutta over ``substeps`` equal substeps of each communication step (inputs held,
no error control, the tolerance of ``fmi2SetupExperiment`` is ignored). When that is safe:
``docs/solver.md``.

The default build's bytes never depend on this module: a DOPRI5 solver at the model's own
tolerance writes no extra line anywhere, so ``fmus/*.fmu`` rebuild byte for byte.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["Solver", "DEFAULT_SOLVER", "parse_solver"]

RK4_DEFAULT_SUBSTEPS = 1
RK4_MAX_SUBSTEPS = 1000  # beyond this DOPRI5 is cheaper for any smooth model


@dataclass(frozen=True)
class Solver:
    """The integrator compiled into ``fmi2DoStep``.

    Parameters
    ----------
    method:
        ``"dopri5"`` (adaptive Dormand-Prince 5(4), the default) or ``"rk4"`` (classic fixed-step
        Runge-Kutta 4).
    tolerance:
        DOPRI5 only: the FMU's default relative and absolute tolerance; ``None`` keeps the model's
        ``experiment(Tolerance=...)``. Written into ``DefaultExperiment`` too, so a master that
        passes the default experiment's tolerance gets the same integrator.
    substeps:
        RK4 only: equal RK4 steps per communication step (a 1 ms step with 4 substeps integrates
        with 0.25 ms).
    """

    method: str = "dopri5"
    tolerance: float | None = None
    substeps: int = RK4_DEFAULT_SUBSTEPS

    def __post_init__(self) -> None:
        if self.method not in ("dopri5", "rk4"):
            raise ValueError(f"unknown solver {self.method!r}: use dopri5[:tol] or rk4[:substeps]")
        if self.method == "dopri5" and self.tolerance is not None and not (math.isfinite(self.tolerance) and self.tolerance > 0):
            raise ValueError(f"dopri5 tolerance must be a positive number, got {self.tolerance!r}")
        if self.method == "rk4" and not (isinstance(self.substeps, int) and 1 <= self.substeps <= RK4_MAX_SUBSTEPS):
            raise ValueError(f"rk4 substeps must be an integer from 1 to {RK4_MAX_SUBSTEPS}, got {self.substeps!r}")

    def is_default_for(self, model_tolerance: float) -> bool:
        """True when this is the exporter's default build for a model with ``model_tolerance``."""
        return self.method == "dopri5" and (self.tolerance is None or self.tolerance == model_tolerance)

    def label(self) -> str:
        """``rk4:4`` or ``dopri5:1e-08``: the ``--solver`` text that gives this solver back."""
        if self.method == "rk4":
            return f"rk4:{self.substeps}"
        return "dopri5" if self.tolerance is None else f"dopri5:{self.tolerance!r}"


DEFAULT_SOLVER = Solver()


def parse_solver(text: str) -> Solver:
    """``"dopri5"``, ``"dopri5:1e-8"``, ``"rk4"`` or ``"rk4:4"`` as a :class:`Solver`.

    Raises
    ------
    ValueError
        The text names no solver or its number is not valid for it; the message says what is.
    """
    method, _, arg = text.strip().partition(":")
    method = method.lower()
    if method == "dopri5":
        if not arg:
            return Solver("dopri5")
        try:
            tol = float(arg)
        except ValueError:
            raise ValueError(f"--solver {text}: the DOPRI5 tolerance must be a number, e.g. dopri5:1e-8") from None
        return Solver("dopri5", tolerance=tol)
    if method == "rk4":
        if not arg:
            return Solver("rk4")
        try:
            n = int(arg)
        except ValueError:
            raise ValueError(f"--solver {text}: the RK4 substeps must be an integer, e.g. rk4:4") from None
        return Solver("rk4", substeps=n)
    raise ValueError(f"--solver {text}: unknown solver; use dopri5[:tol] or rk4[:substeps]")
