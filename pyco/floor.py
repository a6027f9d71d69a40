"""The floor: what the FMU itself costs, its ``fmi2DoStep`` called from C in a loop, no master around it.

Every speed figure of pyco is a ratio to this number (``fmu_c_loop`` in ``make bench``; the
studies' "FMU-bound floor"), so it is measured, on this machine and in the same run as what it is
compared with, never taken from a table. The loops are compiled at measurement time into a
temporary directory (nothing cached, nothing to trust on disk), with the compiler the batch helper
uses (``CC``, default gcc).

    >>> from pyco import Plant
    >>> from pyco.floor import dostep_floor
    >>> us = dostep_floor(Plant("fmus/DFJM.fmu"), step=1e-3, n_steps=2000) * 1e6  # doctest: +SKIP
"""

from __future__ import annotations

import ctypes
import os
import shlex
import shutil
import statistics
import subprocess
import tempfile
import time
from pathlib import Path
from typing import Mapping

import numpy as np

from .master import RunSettings, begin_instance
from .plant import Plant

__all__ = ["FloorUnavailable", "c_loop_library", "dostep_floor", "replay_floor"]


class FloorUnavailable(RuntimeError):
    """The floor cannot be measured here (no C compiler, or not an FMI 2.0 co-simulation plant)."""


_C_LOOP = r"""
#include <stddef.h>
typedef int (*do_step_t)(void *, double, double, int);
typedef int (*set_real_t)(void *, const unsigned int *, size_t, const double *);
int pyco_dostep_loop(do_step_t do_step, void *comp, double t0, double h, long n) {
    for (long k = 0; k < n; k++) {
        int status = do_step(comp, t0 + k * h, h, 1);
        if (status > 1) return status;
    }
    return 0;
}
/* n_inst instances stepped in lockstep: step k of every instance, then step k + 1 */
int pyco_dostep_lockstep(do_step_t do_step, void *const *comps, int n_inst, double t0, double h, long n) {
    for (long k = 0; k < n; k++) {
        for (int i = 0; i < n_inst; i++) {
            int status = do_step(comps[i], t0 + k * h, h, 1);
            if (status > 1) return status;
        }
    }
    return 0;
}
/* the same with the inputs of step k set first (a closed loop's recorded inputs replayed):
   u holds n rows of n_in values */
int pyco_replay_inputs(set_real_t set_real, do_step_t do_step, void *comp, const unsigned int *vr, size_t n_in,
                       const double *u, double t0, double h, long n) {
    for (long k = 0; k < n; k++) {
        int status = set_real(comp, vr, n_in, u + k * n_in);
        if (status <= 1) status = do_step(comp, t0 + k * h, h, 1);
        if (status > 1) return status;
    }
    return 0;
}
/* The other side of the floor: FMI calls that do nothing, for a master's own cost without the FMU's
   (make bench: batched_100_no_fmu); the outputs keep whatever the buffer holds. */
int pyco_null_set_real(void *comp, const unsigned int *vr, size_t n, const double *value) { return 0; }
int pyco_null_do_step(void *comp, double t, double h, int no_prior) { return 0; }
int pyco_null_get_real(void *comp, const unsigned int *vr, size_t n, double *value) { return 0; }
"""


def c_loop_library(tmp: Path) -> ctypes.CDLL:
    """Compile the floor's C loops into ``tmp`` and load them (``pyco_dostep_loop``,
    ``pyco_dostep_lockstep``, ``pyco_replay_inputs``, their argument types declared, and the
    do-nothing ``pyco_null_set_real`` / ``pyco_null_do_step`` / ``pyco_null_get_real``)."""
    src, lib = Path(tmp) / "dostep_loop.c", Path(tmp) / "dostep_loop.so"
    src.write_text(_C_LOOP)
    cc = shlex.split(os.environ.get("CC") or "gcc")
    if not cc or shutil.which(cc[0]) is None:
        cc = [shutil.which("cc") or ""]
    if not cc[0]:
        raise FloorUnavailable("the FMU floor needs a C compiler (gcc or cc; set CC)")
    done = subprocess.run([*cc, "-O2", "-shared", "-fPIC", "-o", str(lib), str(src)], capture_output=True, text=True)
    if done.returncode != 0:
        raise FloorUnavailable(f"the FMU floor's C loop did not compile: {done.stderr.strip()[:200]}")
    dll = ctypes.CDLL(str(lib))
    dll.pyco_dostep_loop.restype = ctypes.c_int
    dll.pyco_dostep_loop.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_long]
    dll.pyco_dostep_lockstep.restype = ctypes.c_int
    dll.pyco_dostep_lockstep.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int, ctypes.c_double,
                                         ctypes.c_double, ctypes.c_long]
    dll.pyco_replay_inputs.restype = ctypes.c_int
    dll.pyco_replay_inputs.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p,
                                       ctypes.c_size_t, ctypes.c_void_p, ctypes.c_double, ctypes.c_double,
                                       ctypes.c_long]
    return dll


def _plain_cs2(plant: Plant) -> None:
    if plant.fmu.fmi_version != 2 or plant.fmu.interface != "cs":
        raise FloorUnavailable(f"the FMU floor is measured for FMI 2.0 co-simulation, not FMI {plant.fmu.fmi_version} "
                               f"{plant.fmu.interface}")


def _timed(plant: Plant, settings: RunSettings, repeats: int, n: int, loop, what: str) -> float:
    """Median seconds per step of ``loop(dll, instance)`` (``n`` steps, a C status back), each repeat
    from a freshly initialised instance of ``plant``."""
    _plain_cs2(plant)
    inst = plant.instances(1)[0]
    times = []
    with tempfile.TemporaryDirectory(prefix="pyco-floor-") as tmp:
        dll = c_loop_library(Path(tmp))
        for _ in range(repeats):
            begin_instance(plant, inst, settings)
            inst.exit_initialization_mode()
            t0 = time.perf_counter()
            status = loop(dll, inst)
            times.append((time.perf_counter() - t0) / n)
            if status > 1:
                raise FloorUnavailable(f"{what} failed with status {status} in the floor's loop")
    return statistics.median(times)


def replay_floor(plant: Plant, inputs: Mapping[str, np.ndarray], settings: RunSettings, repeats: int = 1) -> float:
    """Seconds per ``fmi2DoStep`` of ``plant`` with a closed loop's inputs replayed, looped in C.

    A feedback input can make an adaptive solver inside the FMU take more steps than the open loop
    does (a chattering control, a stiff transient), so this is the FMU's own cost *of that closed
    loop*: the floor a master driving it could reach.

    Parameters
    ----------
    plant:
        An FMI 2.0 co-simulation plant.
    inputs:
        Input variable name -> the value held over each communication step (as recorded by a
        run: row k is the value over step k; the last row, the run's end, is not stepped).
    settings:
        The run's settings (start time, step, parameters, initial state).
    repeats:
        Measurements; the median is returned (each from a freshly initialised instance).
    """
    names = list(inputs)
    if not names:
        raise FloorUnavailable("replay_floor needs at least one input")
    u = np.ascontiguousarray(np.column_stack([np.asarray(inputs[n], float) for n in names])[:-1])
    n = len(u)
    if n < 1:
        raise FloorUnavailable("replay_floor needs a run of at least one step")
    vrs = np.array([plant.variable(nm).value_reference for nm in names], dtype=np.uint32)

    def loop(dll, inst):
        fns = [ctypes.cast(inst._lib[f], ctypes.c_void_p) for f in ("fmi2SetReal", "fmi2DoStep")]
        return dll.pyco_replay_inputs(fns[0], fns[1], ctypes.c_void_p(inst._component), vrs.ctypes.data, len(names),
                                      u.ctypes.data, settings.start_time, settings.step, n)

    return _timed(plant, settings, repeats, n, loop, "fmi2SetReal/fmi2DoStep")


def dostep_floor(plant: Plant, step: float, n_steps: int = 5000, repeats: int = 3,
                 settings: RunSettings | None = None) -> float:
    """Seconds per ``fmi2DoStep`` of ``plant``, open loop (inputs at their start values), looped in C.

    Parameters
    ----------
    plant:
        An FMI 2.0 co-simulation plant.
    step:
        The communication step size (s).
    n_steps:
        Steps per measurement, from the start time.
    repeats:
        Measurements; the median is returned (each from a freshly initialised instance).
    settings:
        Start time, parameters and initial state (default: the FMU's own, from t = 0).
    """
    s = settings or RunSettings(stop_time=n_steps * step, step=step)

    def loop(dll, inst):
        do_step = ctypes.cast(inst._lib["fmi2DoStep"], ctypes.c_void_p)
        return dll.pyco_dostep_loop(do_step, ctypes.c_void_p(inst._component), s.start_time, step, n_steps)

    return _timed(plant, s, repeats, n_steps, loop, "fmi2DoStep")
