"""Cost per communication step of the ways to drive the DFJM FMU, measured side by side in one run.

    python studies/bench.py [--budget smoke|default] [--out results/bench]

Each method runs the same closed loop (u = -k * theta, 1 ms steps) except ``simulate_fmu`` and
``raw_dostep``, which run open loop. Methods are interleaved over repeats and the median is kept, so
the ratios compare like with like on a machine whose speed drifts. Writes ``bench.json`` and
``bench.md`` (with ratios to ``raw_dostep``).
"""

from __future__ import annotations

import argparse
import ctypes
import json
import platform
import statistics
import sys
import time
from pathlib import Path

import fmpy
from fmpy.fmi2 import FMU2Slave

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pyco import Gain, Master, Plant, RunSettings  # noqa: E402

FMU_PATH = ROOT / "fmus" / "DFJM.fmu"
H = 1e-3
K = 2.0


def _slave(plant: Plant) -> FMU2Slave:
    md = plant.fmu.model_description
    s = FMU2Slave(guid=md.guid, unzipDirectory=str(plant.fmu.unzip_dir), modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName="bench")
    s.instantiate()
    return s


def _init(s: FMU2Slave) -> None:
    s.reset()
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()


def raw_dostep(plant: Plant, slave: FMU2Slave, n: int) -> float:
    """fmi2DoStep alone, one pre-bound ctypes call per step: the FMU's own cost plus one call."""
    _init(slave)
    fn = slave.dll["fmi2DoStep"]
    fn.restype = ctypes.c_int
    comp = ctypes.c_void_p(slave.component)
    t, h, true = ctypes.c_double(), ctypes.c_double(H), ctypes.c_int(1)
    t0 = time.perf_counter()
    for k in range(n):
        t.value = k * H
        fn(comp, t, h, true)
    return time.perf_counter() - t0


def fmpy_loop(plant: Plant, slave: FMU2Slave, n: int) -> float:
    """fmpy's FMU2Slave high-level calls: setReal(u), doStep, getReal(outputs)."""
    _init(slave)
    vr_u = [plant.variable("u").value_reference]
    vr_y = [plant.variable(r).value_reference for r in plant.roles.outputs]
    t0 = time.perf_counter()
    y = slave.getReal(vr_y)
    for k in range(n):
        slave.setReal(vr_u, [-K * y[0]])
        slave.doStep(k * H, H)
        y = slave.getReal(vr_y)
    return time.perf_counter() - t0


def master_scalar(plant: Plant, slave: FMU2Slave, n: int) -> float:
    """pyco's master with a proportional controller block, recording every step."""
    master = Master(plant, [Gain("theta", "u", -K)])
    res = master.run(RunSettings(stop_time=n * H, step=H))
    assert res.ok, res.message
    return res.wall_time


def simulate_fmu(plant: Plant, slave: FMU2Slave, n: int) -> float:
    """fmpy.simulate_fmu, open loop, output every step (it extracts and instantiates per call)."""
    t0 = time.perf_counter()
    fmpy.simulate_fmu(str(FMU_PATH), stop_time=n * H, step_size=H, output_interval=H)
    return time.perf_counter() - t0


METHODS = {"raw_dostep": raw_dostep, "fmpy_loop": fmpy_loop, "master_scalar": master_scalar,
           "simulate_fmu": simulate_fmu}


def measure(n_steps: int, repeats: int) -> dict[str, float]:
    plant = Plant(FMU_PATH)
    slave = _slave(plant)
    times: dict[str, list[float]] = {m: [] for m in METHODS}
    for fn in METHODS.values():  # warm-up: imports, page faults, first extraction
        fn(plant, slave, 200)
    for _ in range(repeats):
        for name, fn in METHODS.items():
            times[name].append(fn(plant, slave, n_steps))
    slave.freeInstance()
    plant.close()
    return {name: statistics.median(ts) / n_steps * 1e6 for name, ts in times.items()}


def write(per_step_us: dict[str, float], n_steps: int, repeats: int, out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    base = per_step_us["raw_dostep"]
    meta = {"steps_per_run": n_steps, "repeats": repeats, "step_s": H, "python": platform.python_version(),
            "fmpy": fmpy.__version__, "machine": platform.machine(), "when": time.strftime("%Y-%m-%d %H:%M:%S")}
    per_run_ms = {k: v * 15000 / 1000 for k, v in per_step_us.items()}  # a 15 s run at 1 ms
    (out / "bench.json").write_text(json.dumps({"per_step_us": per_step_us, "per_run_ms": per_run_ms, "meta": meta},
                                               indent=2) + "\n")
    lines = ["| method | us per step | ms per 15 s run | ratio to raw_dostep | ratio to fmpy_loop |",
             "|---|---:|---:|---:|---:|"]
    for name, us in per_step_us.items():
        lines.append(f"| `{name}` | {us:.2f} | {per_run_ms[name]:.1f} | {us / base:.2f} | "
                     f"{us / per_step_us['fmpy_loop']:.2f} |")
    text = "\n".join(lines) + "\n"
    (out / "bench.md").write_text(
        f"# Cost per communication step (DFJM FMU, 1 ms)\n\n{text}\n"
        f"Median of {repeats} interleaved repeats of {n_steps} steps; {meta['when']}, Python {meta['python']}, "
        f"fmpy {meta['fmpy']}.\n")
    print(text)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--budget", choices=["smoke", "default"], default="default")
    parser.add_argument("--out", type=Path, default=ROOT / "results" / "bench")
    args = parser.parse_args(argv)
    n_steps, repeats = (2000, 3) if args.budget == "smoke" else (15000, 7)
    write(measure(n_steps, repeats), n_steps, repeats, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
