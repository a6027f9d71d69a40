"""What a closed-loop DFJM run costs, by way of driving it, measured side by side in one run.

    python studies/bench.py [--budget smoke|default] [--out results/bench] [--scaling] [--rk4-substeps N]

Every method runs the ARSMC-FBL closed loop at the paper's point B (1 ms communication step), except
``fmu_c_loop`` (the FMU's own ``fmi2DoStep`` looped in C, open loop: what the FMU itself costs, the
floor for any master) and ``raw_dostep`` (the same from Python, one pre-bound ctypes call per step:
the floor for a master that calls the FMU from Python once per step and instance). Methods are interleaved
over repeats and the median kept, so the ratios compare like with like on a machine whose speed
drifts. Writes ``bench.json`` (``per_step_us`` and ``per_run_ms``, per instance) and ``bench.md``.

* ``fmpy_loop``: fmpy's FMU2Slave setReal / doStep / getReal with the controller in between;
* ``master_scalar``: :class:`pyco.Master`, one run;
* ``batched_N``: :class:`pyco.batch.BatchMaster`, N runs in lockstep (cost per instance), on the compiled
  lockstep loop (:mod:`pyco.lockstep`) when numba is there; ``batched_100_interpreted`` the same on the
  interpreted loop, ``batched_100_python_loop`` without the C helper for the FMU calls either;
* ``fmu_c_loop_lockstep_100``: ``fmu_c_loop`` for 100 instances in turn, step by step (the floor of any
  lockstep master);
* ``fmu_c_loop_closed``: ``fmu_c_loop`` with the closed loop's inputs set before each step (the floor
  of this closed loop; a feedback input could make the FMU's adaptive solver work harder);
* ``batched_100_no_fmu``: ``batched_100`` with the FMU's ``fmi2SetReal`` / ``fmi2DoStep`` / ``fmi2GetReal``
  replaced by C functions that do nothing (the plant's outputs stay at their initial values): the
  compiled master's own cost, the controller kernel, the checks, the record and the Python around the
  loop, without the FMU's: a lower bound of the master's share of ``batched_100`` (with the FMU's memory
  in the caches too, the two do not simply add up);
* ``batched_100_study_record``: ``batched_100`` recording only the four signals the DFJM metrics read
  (``METRIC_SIGNALS``), as the studies do; every other ``batched_*`` row records all 24 signals;
* ``numpy_lockstep``: the same closed loop for 100 instances in pure numpy, plant by classic RK4 with
  10 substeps per 1 ms (no FMU: the floor for Python);
* ``scipy_lsoda``: one run as one continuous ODE (plant + K + phi) with ``solve_ivp(method="LSODA")``.

The DOPRI5 and RK4 FMUs side by side: ``fmu_c_loop_rk4`` and ``batched_100_rk4`` are ``fmu_c_loop``
and ``batched_100`` on the same model exported with ``--solver rk4:N`` (built at bench time into a
temporary directory, N = ``--rk4-substeps``, docs/solver.md), interleaved with the others.

With ``--scaling`` it also measures, in the same run, what a batch costs per instance-step against
its size N = 1 .. 1000 (``BatchMaster`` directly) and what a fixed set of runs costs through
``ProcessRunner`` with 1 .. cores workers and through a Dask ``LocalCluster`` of the same size;
``scaling.json``, ``scaling.md`` and ``scaling.png`` hold them.

The bench's process keeps freed memory for reuse as pyco's worker processes do (:mod:`pyco.heap`;
``meta.freed_memory_retained`` in ``bench.json`` says whether the C library allowed it), so a
batch's record costs here what it costs in a study's worker.
"""

from __future__ import annotations

import argparse
import ctypes
import json
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Callable, Sequence

import numpy as np
from fmpy.fmi2 import FMU2Slave

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pyco.arguments import Parser  # noqa: E402
from pyco import Master, Plant, RunSettings  # noqa: E402
from pyco.batch import BatchMaster  # noqa: E402
from pyco.blocks.stack import stack_blocks  # noqa: E402
from pyco.dfjm import PLANT_PARAMETERS, ARSMCController  # noqa: E402
from pyco.dfjm.metrics import METRIC_SIGNALS  # noqa: E402
from pyco.floor import FloorUnavailable, c_loop_library  # noqa: E402
from pyco.heap import retain_freed_memory  # noqa: E402

FMU_PATH = ROOT / "fmus" / "DFJM.fmu"
H = 1e-3
POINT_B = dict(k1=315.7167, k2=558.7352, k3=34.8271, k4=13.0941, lam=9.4526, K0=4678.4326, phi0=49.6325,
               gamma1=275.2667, gamma2=42.5641)
KEYS = ["fmu_c_loop", "raw_dostep", "fmpy_loop", "master_scalar", "batched_1", "batched_10", "batched_100", "numpy_lockstep",
        "scipy_lsoda"]
# measured too, to justify the choice of the compiled helper and of the compiled lockstep loop
# (pyco.lockstep, used by batched_N when every block has a kernel); reported apart from the fixed keys
ALTERNATIVES = ["batched_100_python_loop", "batched_100_interpreted", "fmu_c_loop_closed", "fmu_c_loop_lockstep_100",
                "batched_100_no_fmu", "batched_100_study_record"]
# the same floor and batch on the RK4 build of the model (pyco.export --solver rk4:N)
RK4_KEYS = ["fmu_c_loop_rk4", "batched_100_rk4"]
RK4_SUBSTEPS = 1  # docs/solver.md: 1 ms steps of the DFJM plant need no more for f1, f2 to 1e-8


def controller() -> ARSMCController:
    return ARSMCController(**POINT_B)


def _params(plant: Plant) -> list[float]:
    inst = plant.instance
    inst.reset()
    inst.setup_experiment()
    inst.enter_initialization_mode()
    inst.exit_initialization_mode()
    return inst.get_real([plant.variable(r).value_reference for r in PLANT_PARAMETERS])


def build_rk4_fmu(substeps: int, out: Path) -> Path:
    """``modelica/DFJM.mo`` exported with ``--solver rk4:substeps`` into ``out``, its role file beside it."""
    from pyco.export import Solver, export_fmu

    fmu = export_fmu(ROOT / "modelica" / "DFJM.mo", out / "DFJM.fmu", solver=Solver("rk4", substeps=substeps)).path
    shutil.copy(FMU_PATH.with_suffix(".toml"), out / "DFJM.toml")
    return fmu


def _slave(plant: Plant, name: str) -> FMU2Slave:
    md = plant.fmu.model_description
    slave = FMU2Slave(guid=md.guid, unzipDirectory=str(plant.fmu.unzip_dir),
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
    slave.instantiate()
    return slave


class Bench:
    def __init__(self, n_steps: int, rk4_fmu: Path | None = None):
        self.n = n_steps
        self.plant = Plant(FMU_PATH)
        self.params = _params(self.plant)
        self.slave = _slave(self.plant, "bench")
        self._tmp = tempfile.TemporaryDirectory(prefix="pyco-bench-")
        try:
            self._c_loop = c_loop_library(Path(self._tmp.name))
        except FloorUnavailable as exc:
            raise SystemExit(f"bench: {exc}") from None
        self.masters = {n: BatchMaster(self.plant, [[controller()] for _ in range(n)]) for n in (1, 10, 100)}
        t0 = time.perf_counter()
        self.masters[100].run([RunSettings(stop_time=10 * H, step=H)] * 100)  # instantiate all 100 once
        self.first_batch_s = time.perf_counter() - t0  # includes compiling the lockstep loop (pyco.lockstep)
        self.lockstep = self.masters[100].lockstep_reason or "compiled"
        self.batched_100_no_fmu(steps=10)  # compiles the loop bound to the do-nothing FMI calls
        self.rk4_plant = self.rk4_slave = self.rk4_master = None
        if rk4_fmu is not None:
            self.rk4_plant = Plant(rk4_fmu)
            self.rk4_slave = _slave(self.rk4_plant, "bench-rk4")
            self.rk4_master = BatchMaster(self.rk4_plant, [[controller()] for _ in range(100)])
            self.rk4_master.run([RunSettings(stop_time=10 * H, step=H)] * 100)

    def _init_slave(self, slave: FMU2Slave | None = None) -> None:
        s = slave or self.slave
        s.reset()
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        s.exitInitializationMode()

    # each returns seconds per instance-step
    def fmu_c_loop(self, slave: FMU2Slave | None = None) -> float:
        slave = slave or self.slave
        self._init_slave(slave)
        do_step = ctypes.cast(slave.dll["fmi2DoStep"], ctypes.c_void_p)
        t0 = time.perf_counter()
        status = self._c_loop.pyco_dostep_loop(do_step, ctypes.c_void_p(slave.component), 0.0, H, self.n)
        elapsed = time.perf_counter() - t0
        assert status == 0, f"fmi2DoStep failed with status {status}"
        return elapsed / self.n

    def fmu_c_loop_closed(self) -> float:
        """``fmu_c_loop`` with the closed loop's inputs (ARSMC-FBL at point B) replayed: the floor of this loop.

        A feedback input keeps the FMU's adaptive solver busier than the open loop does, so this is
        what the closed loop itself costs in the FMU, without any master or controller.
        """
        if not hasattr(self, "_u_closed"):
            res = Master(self.plant, [controller()]).run(RunSettings(stop_time=self.n * H, step=H))
            assert res.ok, res.message
            self._u_closed = np.ascontiguousarray(res.data["u"].to_numpy()[: self.n], dtype=float)
        self._init_slave()
        fns = [ctypes.cast(self.slave.dll[f], ctypes.c_void_p) for f in ("fmi2SetReal", "fmi2DoStep")]
        vr = (ctypes.c_uint * 1)(self.plant.variable("u").value_reference)
        t0 = time.perf_counter()
        status = self._c_loop.pyco_replay_inputs(fns[0], fns[1], ctypes.c_void_p(self.slave.component), vr, 1,
                                                 self._u_closed.ctypes.data, 0.0, H, self.n)
        elapsed = time.perf_counter() - t0
        assert status == 0, f"fmi2SetReal/fmi2DoStep failed with status {status}"
        return elapsed / self.n

    def fmu_c_loop_lockstep_100(self) -> float:
        """``fmu_c_loop`` for 100 instances in lockstep (open loop, in C): the floor of any lockstep master.

        Stepping 100 instances in turn touches 100 instances' memory per step, where one instance
        stays in the cache; the difference to ``fmu_c_loop`` is the price of the lockstep order.
        """
        from pyco.master import begin_instance

        insts = self.plant.instances(100)
        for inst in insts:
            begin_instance(self.plant, inst, RunSettings(stop_time=self.n * H, step=H))
            inst.exit_initialization_mode()
        comps = (ctypes.c_void_p * 100)(*[inst._component for inst in insts])
        do_step = ctypes.cast(insts[0]._lib["fmi2DoStep"], ctypes.c_void_p)
        t0 = time.perf_counter()
        status = self._c_loop.pyco_dostep_lockstep(do_step, comps, 100, 0.0, H, self.n)
        elapsed = time.perf_counter() - t0
        assert status == 0, f"fmi2DoStep failed with status {status}"
        return elapsed / self.n / 100

    def raw_dostep(self) -> float:
        self._init_slave()
        fn = self.slave.dll["fmi2DoStep"]
        fn.restype = ctypes.c_int
        comp = ctypes.c_void_p(self.slave.component)
        t, h, true = ctypes.c_double(), ctypes.c_double(H), ctypes.c_int(1)
        t0 = time.perf_counter()
        for k in range(self.n):
            t.value = k * H
            fn(comp, t, h, true)
        return (time.perf_counter() - t0) / self.n

    def fmpy_loop(self) -> float:
        self._init_slave()
        s, p = self.slave, self.plant
        vr_u = [p.variable("u").value_reference]
        vr_y = [p.variable(r).value_reference for r in ("theta", "alpha", "theta_dot", "alpha_dot")]
        ctrl = controller()
        x = [float(v) for v in ctrl.initial_state()]
        t0 = time.perf_counter()
        y = s.getReal(vr_y)
        for k in range(self.n):
            inputs = (*y, *self.params)
            u = ctrl._outputs(k * H, x, inputs)[0]
            dx = ctrl._derivatives(k * H, x, inputs)
            x = ctrl._constrain([x[0] + H * dx[0], x[1] + H * dx[1]])
            s.setReal(vr_u, [u])
            s.doStep(k * H, H)
            y = s.getReal(vr_y)
        return (time.perf_counter() - t0) / self.n

    def master_scalar(self) -> float:
        res = Master(self.plant, [controller()]).run(RunSettings(stop_time=self.n * H, step=H))
        assert res.ok, res.message
        return res.wall_time / self.n

    def batched(self, n: int, compiled: bool | None = None, kernels: bool | None = None,
                master: BatchMaster | None = None, record: Sequence[str] | None = None, steps: int | None = None,
                check: Callable[[list], None] | None = None) -> float:
        """Seconds per instance-step of ``n`` runs of ``steps`` (default: the budget's) in one batch;
        ``check(results)`` asserts more than that every run ended well (not timed)."""
        steps = steps or self.n
        t0 = time.perf_counter()
        results = (master or self.masters[n]).run([RunSettings(stop_time=steps * H, step=H, record=record)] * n,
                                                  compiled=compiled, kernels=kernels)
        elapsed = time.perf_counter() - t0
        assert all(r.ok for r in results), results[0].message
        if check is not None:
            check(results)
        return elapsed / steps / n

    def batched_100_no_fmu(self, steps: int | None = None) -> float:
        """``batched_100`` on FMI calls that do nothing (:mod:`pyco.floor`'s ``pyco_null_*``): the master's own cost."""
        import pyco.lockstep as lockstep

        null = {"fmi2SetReal": self._c_loop.pyco_null_set_real, "fmi2DoStep": self._c_loop.pyco_null_do_step,
                "fmi2GetReal": self._c_loop.pyco_null_get_real}

        def unmoved(results):
            # the FMU really was not stepped (else this row would silently be batched_100 again)
            theta = results[0].data["theta"].to_numpy()
            assert np.all(theta == theta[0]), "batched_100_no_fmu: the plant moved, the FMU calls were not replaced"

        real = lockstep._fmi_functions  # a batch's loop takes the FMU's function pointers from here
        lockstep._fmi_functions = lambda _lib: real(null)
        try:
            return self.batched(100, kernels=True, steps=steps, check=unmoved)
        finally:
            lockstep._fmi_functions = real

    def numpy_lockstep(self, n: int = 100, sub: int = 10) -> float:
        """Plant in numpy (RK4, ``sub`` substeps per communication step), controller stacked."""
        m, g, hh, J_l, K_s, N1, N2, N3 = self.params
        J_eq = 0.0026
        ctrl = stack_blocks([controller() for _ in range(n)])
        x = np.tile(np.array([-np.pi / 180, 0.0, 0.0, 0.0])[:, None], (1, n))
        xb = [np.array(v, float) for v in ctrl.initial_state()]
        par = [np.full(n, v) for v in self.params]
        c = m * g * hh / J_l

        def f(x, u):
            return np.array([x[2], x[3], K_s / J_eq * x[1] - N2 * x[2] + N3 * u,
                             N1 * x[1] + N2 * x[2] + c * np.sin(x[0] + x[1]) - N3 * u])

        dt = H / sub
        t0 = time.perf_counter()
        for k in range(self.n):
            inputs = (*x, *par)
            u = ctrl._outputs(k * H, xb, inputs)[0]
            dx = ctrl._derivatives(k * H, xb, inputs)
            xb = ctrl._constrain([xb[0] + H * dx[0], xb[1] + H * dx[1]])
            for _ in range(sub):
                k1 = f(x, u)
                k2 = f(x + dt / 2 * k1, u)
                k3 = f(x + dt / 2 * k2, u)
                k4 = f(x + dt * k3, u)
                x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        return (time.perf_counter() - t0) / self.n / n

    def scipy_lsoda(self) -> float:
        from scipy.integrate import solve_ivp

        ctrl = controller()
        par = self.params

        def rhs(t, y):
            inputs = (*y[:4], *par)
            xb = [y[4], y[5]]
            u = ctrl._outputs(t, xb, inputs)[0]
            dK, dphi = ctrl._derivatives(t, xb, inputs)
            m, g, hh, J_l, K_s, N1, N2, N3 = par
            return [y[2], y[3], K_s / 0.0026 * y[1] - N2 * y[2] + N3 * u,
                    N1 * y[1] + N2 * y[2] + m * g * hh / J_l * np.sin(y[0] + y[1]) - N3 * u, dK, dphi]

        y0 = [-np.pi / 180, 0.0, 0.0, 0.0, POINT_B["K0"], POINT_B["phi0"]]
        t0 = time.perf_counter()
        sol = solve_ivp(rhs, (0.0, self.n * H), y0, method="LSODA", rtol=1e-8, atol=1e-10,
                        t_eval=np.arange(self.n + 1) * H)
        assert sol.success
        return (time.perf_counter() - t0) / self.n

    def methods(self):
        return {"fmu_c_loop": self.fmu_c_loop, "raw_dostep": self.raw_dostep, "fmpy_loop": self.fmpy_loop, "master_scalar": self.master_scalar,
                "batched_1": lambda: self.batched(1), "batched_10": lambda: self.batched(10),
                "batched_100": lambda: self.batched(100), "numpy_lockstep": self.numpy_lockstep,
                "batched_100_python_loop": lambda: self.batched(100, compiled=False, kernels=False),
                "batched_100_interpreted": lambda: self.batched(100, kernels=False),
                "fmu_c_loop_closed": self.fmu_c_loop_closed, "fmu_c_loop_lockstep_100": self.fmu_c_loop_lockstep_100,
                "batched_100_no_fmu": self.batched_100_no_fmu,
                "batched_100_study_record": lambda: self.batched(100, record=list(METRIC_SIGNALS)),
                "scipy_lsoda": self.scipy_lsoda,
                "fmu_c_loop_rk4": lambda: self.fmu_c_loop(self.rk4_slave),
                "batched_100_rk4": lambda: self.batched(100, master=self.rk4_master)}

    def close(self) -> None:
        self.slave.freeInstance()
        self.plant.close()
        if self.rk4_plant is not None:
            self.rk4_slave.freeInstance()
            self.rk4_plant.close()
        self._tmp.cleanup()


def measure(n_steps: int, repeats: int, rk4_fmu: Path | None = None) -> dict[str, float]:
    """Median us per instance-step of every method (and the RK4 rows when ``rk4_fmu`` is given)."""
    bench = Bench(n_steps, rk4_fmu)
    keys = KEYS + ALTERNATIVES + (RK4_KEYS if rk4_fmu is not None else [])
    times: dict[str, list[float]] = {k: [] for k in keys}
    methods = bench.methods()
    for _ in range(repeats):
        for key in keys:
            times[key].append(methods[key]())
    bench.close()
    print(f"bench: lockstep loop {bench.lockstep}; first batch of 100 (with its compile, or its load from the cache) {bench.first_batch_s:.2f} s")
    return {k: statistics.median(v) * 1e6 for k, v in times.items()}


def write(per_step_us: dict[str, float], n_steps: int, repeats: int, out: Path, rk4_substeps: int | None = None,
          retained: bool | None = None) -> None:
    out.mkdir(parents=True, exist_ok=True)
    alternatives = {k: per_step_us.pop(k) for k in ALTERNATIVES}
    rk4 = {k: per_step_us.pop(k) for k in RK4_KEYS if k in per_step_us}
    per_run_ms = {k: v * 15000 / 1000 for k, v in per_step_us.items()}  # a 15 s run at 1 ms
    meta = {"steps_per_measurement": n_steps, "repeats": repeats, "step_s": H, "python": platform.python_version(),
            "numpy": np.__version__, "machine": platform.machine(), "when": time.strftime("%Y-%m-%d %H:%M:%S"),
            "freed_memory_retained": retained}
    solvers = {"dopri5": {"fmu_c_loop": per_step_us["fmu_c_loop"], "batched_100": per_step_us["batched_100"]}}
    if rk4:
        solvers[f"rk4:{rk4_substeps}"] = {"fmu_c_loop": rk4["fmu_c_loop_rk4"], "batched_100": rk4["batched_100_rk4"]}
    (out / "bench.json").write_text(json.dumps({"per_step_us": per_step_us, "per_run_ms": per_run_ms,
                                                "alternatives_per_step_us": alternatives, "rk4_per_step_us": rk4,
                                                "solvers_per_step_us": solvers, "meta": meta}, indent=2) + "\n")
    floor, base = per_step_us["fmu_c_loop"], per_step_us["raw_dostep"]
    lines = ["| method | us per instance-step | ms per 15 s run | ratio to fmu_c_loop (the FMU's own cost) "
             "| ratio to raw_dostep |", "|---|---:|---:|---:|---:|"]
    for k in KEYS:
        lines.append(f"| `{k}` | {per_step_us[k]:.3f} | {per_run_ms[k]:.1f} | {per_step_us[k] / floor:.2f} "
                     f"| {per_step_us[k] / base:.2f} |")
    for k, v in alternatives.items():
        lines.append(f"| ({k}) | {v:.3f} | {v * 15:.1f} | {v / floor:.2f} | {v / base:.2f} |")
    lines += ["", "| FMU solver | fmu_c_loop (us) | batched_100 (us) | batched_100 / its fmu_c_loop "
              "| fmu_c_loop / DOPRI5's |", "|---|---:|---:|---:|---:|"]
    for name, row in solvers.items():
        lines.append(f"| {name} | {row['fmu_c_loop']:.3f} | {row['batched_100']:.3f} | "
                     f"{row['batched_100'] / row['fmu_c_loop']:.2f} | {row['fmu_c_loop'] / floor:.3f} |")
    table = "\n".join(lines) + "\n"
    (out / "bench.md").write_text(
        "# Cost of a closed-loop DFJM run (ARSMC-FBL at point B, 1 ms)\n\n" + table +
        f"\nMedian of {repeats} interleaved repeats of {n_steps} steps; {meta['when']}, Python {meta['python']}, "
        f"numpy {meta['numpy']}. ms per run = us per step x 15000 / 1000.\n")
    print(table)


SCALING_N = (1, 3, 10, 30, 100, 300, 1000)


def scaling(n_steps: int, repeats: int, out: Path, floor_us: float) -> dict:
    """us per instance-step against batch size, and wall time of one set of runs against workers."""
    import os

    from pyco.runners import ProcessRunner, RunSpec

    plant = Plant(FMU_PATH)
    per_n, per_n_interpreted = {}, {}
    for n in SCALING_N:
        master = BatchMaster(plant, [[controller()] for _ in range(n)])
        settings = [RunSettings(stop_time=n_steps * H, step=H)] * n
        master.run([RunSettings(stop_time=10 * H, step=H)] * n)  # instantiate outside the timing
        times, times_i = [], []
        for _ in range(repeats):  # the compiled loop (when available) and the interpreted one, interleaved
            for kernels, acc in ((None, times), (False, times_i)):
                t0 = time.perf_counter()
                results = master.run(settings, kernels=kernels)
                acc.append((time.perf_counter() - t0) / n_steps / n)
                assert all(r.ok for r in results)
        per_n[n] = statistics.median(times) * 1e6
        per_n_interpreted[n] = statistics.median(times_i) * 1e6
    plant.close()

    cores = os.cpu_count() or 1
    n_runs = 200
    specs = [RunSpec(str(FMU_PATH), [controller()], RunSettings(stop_time=n_steps * H, step=H), tag=i)
             for i in range(n_runs)]
    per_workers = {}
    for w in range(1, cores + 1):
        with ProcessRunner(workers=w) as runner:
            runner.run(specs[:w], progress=False)  # start the workers and open the FMU in each
            t0 = time.perf_counter()
            results = runner.run(specs, progress=False)
            per_workers[w] = (time.perf_counter() - t0) / n_steps / n_runs * 1e6
        assert all(r.ok for r in results)
    dask_us = None
    try:
        from distributed import Client, LocalCluster

        from pyco.runners import DaskRunner

        with LocalCluster(n_workers=cores, threads_per_worker=1, processes=True, dashboard_address=None) as cluster, \
                Client(cluster) as client:
            runner = DaskRunner(client=client)
            runner.run(specs[:cores], progress=False)
            t0 = time.perf_counter()
            results = runner.run(specs, progress=False)
            dask_us = (time.perf_counter() - t0) / n_steps / n_runs * 1e6
            assert all(r.ok for r in results)
    except ImportError:
        pass

    data = {"batch_us_per_instance_step": per_n, "batch_interpreted_us_per_instance_step": per_n_interpreted,
            "process_runner_us_per_run_step": per_workers,
            "dask_local_cluster_us_per_run_step": dask_us, "dask_workers": cores, "runs": n_runs,
            "fmu_c_loop_us": floor_us, "steps_per_measurement": n_steps, "repeats": repeats}
    (out / "scaling.json").write_text(json.dumps(data, indent=2) + "\n")
    lines = ["| batch size N | us per instance-step | ratio to fmu_c_loop | interpreted (kernels=False) | ratio |",
             "|---:|---:|---:|---:|---:|"]
    lines += [f"| {n} | {v:.3f} | {v / floor_us:.2f} | {per_n_interpreted[n]:.3f} | {per_n_interpreted[n] / floor_us:.2f} |"
              for n, v in per_n.items()]
    lines += ["", f"| runner ({n_runs} runs) | us per run-step (wall / runs / steps) | ratio to fmu_c_loop |",
              "|---|---:|---:|"]
    lines += [f"| ProcessRunner, {w} worker{'s' if w > 1 else ''} | {v:.3f} | {v / floor_us:.2f} |"
              for w, v in per_workers.items()]
    if dask_us is not None:
        lines.append(f"| Dask LocalCluster, {cores} workers | {dask_us:.3f} | {dask_us / floor_us:.2f} |")
    table = "\n".join(lines) + "\n"
    (out / "scaling.md").write_text("# Batch size and workers (ARSMC-FBL at point B, 1 ms)\n\n" + table)
    print(table)

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    ax.loglog(list(per_n), list(per_n.values()), "o-", label="BatchMaster, compiled lockstep loop")
    ax.loglog(list(per_n_interpreted), list(per_n_interpreted.values()), "^-", label="BatchMaster, interpreted")
    ax.axhline(floor_us, color="k", ls="--", label="fmu_c_loop (the FMU's own cost)")
    for w, v in per_workers.items():
        ax.plot([100], [v], "s", label=f"ProcessRunner, {w} worker(s), per run-step")
    ax.set_xlabel("instances in lockstep N")
    ax.set_ylabel("us per instance-step")
    ax.set_title("Cost per instance-step against batch size")
    ax.legend(fontsize=8, loc="upper right")
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / "scaling.png", dpi=120)
    plt.close(fig)
    return data


def main(argv=None) -> int:
    parser = Parser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--budget", choices=["smoke", "default"], default="default")
    parser.add_argument("--out", type=Path, default=ROOT / "results" / "bench")
    parser.add_argument("--scaling", action="store_true",
                        help="also measure batch sizes 1..1000 and workers 1..cores (ProcessRunner, Dask)")
    parser.add_argument("--rk4-substeps", type=int, default=RK4_SUBSTEPS, metavar="N",
                        help=f"RK4 substeps per 1 ms step of the RK4 FMU measured beside DOPRI5 (default {RK4_SUBSTEPS}; "
                             "0: leave the RK4 rows out)")
    args = parser.parse_args(argv)
    if args.rk4_substeps < 0:
        parser.error(f"--rk4-substeps must be 0 (no RK4 rows) or a positive integer, got {args.rk4_substeps}")
    n_steps, repeats = (500, 1) if args.budget == "smoke" else (5000, 5)
    retained = retain_freed_memory()  # as in a study's worker processes (pyco.heap)
    if args.budget == "smoke":
        print("bench: smoke budget (500 steps, 1 repeat): the figures are indicative only; "
              "the README's table comes from the default budget")
    with tempfile.TemporaryDirectory(prefix="pyco-bench-rk4-") as rk4_dir:
        rk4_fmu = build_rk4_fmu(args.rk4_substeps, Path(rk4_dir)) if args.rk4_substeps else None
        per_step = measure(n_steps, repeats, rk4_fmu)
    write(dict(per_step), n_steps, repeats, args.out, args.rk4_substeps or None, retained)
    if args.scaling:
        scaling(n_steps if args.budget == "default" else 200, 3 if args.budget == "default" else 1, args.out,
                per_step["fmu_c_loop"])
    print(f"results in {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
