"""The compiled lockstep path: a batch's blocks and FMI calls stepped by numba-compiled code.

:class:`pyco.batch.BatchMaster` steps N instances side by side, but in Python: each step costs a
fixed overhead plus the blocks' numpy work, several times what the FMU itself costs. Here the
whole step (plant outputs into the signals, every block's outputs and Euler state update for each
instance, the bound and finiteness checks, recording, and set/doStep/get through the FMU's own
function pointers) runs as one compiled loop over steps, leaving Python only when something
happens.

A block opts in by having a **kernel** (:class:`Kernel`): an ``@numba.njit`` function computing
one instance's outputs and state derivatives, ``step(t, h, x, u, p, y, dx)``, with ``p`` that
instance's numbers (taken from the stacked block), and optionally ``constrain(x, p)`` applied after
the Euler step. A block class provides one with a method ``lockstep_kernel(self) -> Kernel`` (on the
stacked block) or through :func:`register_kernel`; a block without one keeps the whole batch on the
interpreted path, and :func:`plan` says why.

The same results as the interpreted path, step by step: the compiled loop checks every condition
that would stop an instance (outputs beyond the bound or non-finite, a block state or plant input
non-finite) *before* it commits a step, and returns to the interpreted loop at that step, which
then runs it and stops the instances exactly as it always does. An FMU failure (status above
Warning) returns right after the step, and the interpreted loop's own code handles it. The
wall-clock limit is charged inside the loop, every 8 steps as the interpreted loop does, each
running instance its share of the time since the last reading (``clock_gettime``, the clock of
``time.perf_counter``); the loop returns right after the step at which an instance goes over, and
the interpreted loop stops it. So the compiled path adds no rule of its own for statuses. It also
returns every :data:`SLICE` seconds, so a watching runner sees progress and Ctrl-C is heard.
(Where libc's ``clock_gettime`` cannot be loaded, a timed loop returns every 8 steps instead and
Python charges the time, which costs about a fifth more per step at N = 100.)

The loop is generated per block layout and compiled on first use (one to three seconds;
docs/lockstep.md has the measurements), then kept on disk (:func:`cache_dir`, numba's cache) and
loaded by later processes, when every kernel can be fingerprinted (:func:`_fingerprint`). In a
process, compiled loops are kept keyed by layout and kernels. The FMU's functions (and
``memmove``, the clock) are arguments of the loop, not constants in its machine code, so one
compiled loop serves every plant with that layout.
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import inspect
import os
import sys
import shutil
import tempfile
import time
import types
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from .blocks.base import BlockContractError

__all__ = ["Kernel", "KernelMismatch", "register_kernel", "kernel_for", "plan", "CompiledLoop", "available", "BEFORE",
           "AFTER", "DONE"]

# what the compiled loop returns with the step k it stopped at
BEFORE = 0  # step k not taken: something at k stops an instance; the interpreted loop runs step k
AFTER = 1  # step k taken through doStep; the interpreted loop runs its post-step checks for k
DONE = 2  # the last step (k = n_steps) taken and recorded
SLICE = 0.25  # s: the longest the compiled loop runs before handing back (progress, Ctrl-C)
# how _compile turns a loop's source into machine code (flags, inlining): part of the disk cache's
# key (with the source itself); change it when that changes
_LOOP_FORMAT = "njit(_nrt=False), kernels njit(inline='always'), 2026-12-20"


@dataclass
class Kernel:
    """One stacked block's compiled step.

    Parameters
    ----------
    step:
        ``@njit`` function ``step(t, h, x, u, p, y, dx)`` for one instance: reads time ``t``, the
        communication step ``h``, states ``x``, inputs ``u`` and numbers ``p`` (1-D float arrays),
        writes outputs ``y`` and state derivatives ``dx`` in place. It must compute what the block's
        ``_outputs`` and ``_derivatives`` do, operation for operation (a test compares them). A
        kernel that allocates no array lets the loop compile without numba's reference counting
        (about a third faster at N = 100); one that does still works, on the slower loop.
    params:
        ``(N, P)`` float array: row ``i`` is ``p`` for instance ``i``.
    constrain:
        Optional ``@njit`` ``constrain(x, p)``, in place, after each Euler step (the block's ``_constrain``).
    """

    step: Callable
    params: np.ndarray
    constrain: Callable | None = None


class KernelMismatch(BlockContractError):
    """A block's lockstep kernel computes other values than the block's own Python methods.

    Which path a run takes depends on its batch (a run alone is never compiled), so a kernel that
    disagrees with its block would make the same run's result depend on its batch-mates: the
    batch refuses instead (:meth:`CompiledLoop.check_kernels`).
    """


# how far a kernel's value may be from its block's (relative, and absolute near zero): rounding of
# the same arithmetic in another order passes, a wrong term or sign does not
KERNEL_RTOL, KERNEL_ATOL = 1e-9, 1e-12

_REGISTRY: dict[type, Callable] = {}
_LOOPS: dict[tuple, Callable] = {}  # compiled loops of this process (a compile cache, not state of any run)


def register_kernel(cls: type, factory: Callable) -> None:
    """Give blocks of class ``cls`` (exactly) a kernel: ``factory(stacked_block, n) -> Kernel | str``.

    A string is the reason the block has no kernel in this configuration (it then runs interpreted).
    """
    _REGISTRY[cls] = factory


def available() -> str | None:
    """None when numba can be imported, else the reason."""
    try:
        import numba  # noqa: F401
    except ImportError as exc:  # pragma: no cover - numba is a dependency; this is for stripped installs
        return f"numba is not installed ({exc})"
    return None


def kernel_for(block, n: int) -> Kernel | str:
    """The kernel of a stacked block of ``n`` instances, or the reason it has none."""
    from .blocks import kernels as _generic  # noqa: F401  (registers the generic blocks' kernels)

    own = getattr(block, "lockstep_kernel", None)
    if own is not None:
        k = own()
    elif type(block) in _REGISTRY:
        k = _REGISTRY[type(block)](block, n)
    else:
        return f"{type(block).__name__} has no lockstep kernel"
    if isinstance(k, Kernel):
        k.params = np.ascontiguousarray(np.broadcast_to(np.asarray(k.params, float), (n, np.shape(k.params)[-1])))
    return k


def plan(blocks: Sequence, wiring, settings, stepper) -> tuple["CompiledLoop | None", str]:
    """A compiled loop for this batch, or None and one line saying why it runs interpreted."""
    reason = available()
    if reason:
        return None, reason
    w = wiring
    if not stepper.compiled:
        return None, "the FMU calls are not on the compiled helper (FMI 3, non-Real variables or no C compiler)"
    if w.param_writes:
        return None, "a block writes plant parameters (set per change, in Python)"
    if any(k != "float" for k in w.kinds) or any(v.kind != "float" for v in w.outputs):
        return None, "a signal is not a float"
    if not settings.allow_out_of_range and w.ranged_inputs:
        return None, "a plant input has a declared range, checked per value in Python"
    if w.record_dtype(range(len(w.signals))) is not float:
        return None, "a recorded signal needs exact (object) values"
    kernels = []
    for b in w.order:
        k = kernel_for(blocks[b], stepper.n)
        if isinstance(k, str):
            return None, k
        kernels.append(k)
    return CompiledLoop(blocks, w, settings, stepper, kernels), ""


def _fmi_functions(lib) -> tuple:
    # pointer arguments declared as 64-bit integers: the same registers in the C ABI, and numba
    # passes integers (array addresses plus offsets) without casts
    p, u64 = ctypes.c_int64, ctypes.c_int64
    set_real = ctypes.CFUNCTYPE(ctypes.c_int, p, u64, ctypes.c_size_t, u64)
    do_step = ctypes.CFUNCTYPE(ctypes.c_int, p, ctypes.c_double, ctypes.c_double, ctypes.c_int)
    get_real = ctypes.CFUNCTYPE(ctypes.c_int, p, u64, ctypes.c_size_t, u64)
    return tuple(proto(ctypes.cast(lib[name], ctypes.c_void_p).value) for proto, name in
                 ((set_real, "fmi2SetReal"), (do_step, "fmi2DoStep"), (get_real, "fmi2GetReal")))


@functools.cache
def _memmove() -> Callable:
    """ctypes' own ``memmove`` (present wherever ctypes is), with the loop's integer pointers."""
    proto = ctypes.CFUNCTYPE(ctypes.c_int64, ctypes.c_int64, ctypes.c_int64, ctypes.c_size_t)
    return proto(ctypes.cast(ctypes.memmove, ctypes.c_void_p).value)


@functools.cache  # once per process: the lookup is cheap, but a batch is built many times a second
def _clock() -> tuple | None:
    """libc's ``clock_gettime`` as a ctypes function and the clock id of ``time.perf_counter``, or None."""
    import time

    info = time.get_clock_info("perf_counter").implementation
    ids = {"clock_gettime(CLOCK_MONOTONIC)": getattr(time, "CLOCK_MONOTONIC", None)}
    clk_id = ids.get(info)
    if clk_id is None:
        return None
    try:
        # the symbols already loaded into this process (libc among them); not ctypes.util.find_library,
        # which runs ldconfig or a compiler in a subprocess
        fn = ctypes.CDLL(None)["clock_gettime"]
    except (OSError, AttributeError):
        return None
    proto = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_int, ctypes.c_int64)  # (clockid_t, struct timespec *)
    return proto(ctypes.cast(fn, ctypes.c_void_p).value), clk_id


def _source(layout, clocked: bool) -> str:
    """The loop's Python source for one block layout (compiled by numba); ``clocked``: charge the
    wall clock in the loop (``clock_gettime``), else return every 8 steps of a timed run."""
    n_blocks = len(layout)
    args = ", ".join(f"P{b}" for b in range(n_blocks))
    lines = [
        f"def advance(k, r, n_steps, t0, h, bound, dec, timed, Y, S, X, XN, alive, U, status, comps, n_out,",
        f"            u_base, y_base, in_vr_p, out_vr_p, in_slots, rec_slots, stage, q, stage_base, addr, row_bytes,",
        f"            times, charged, limit, ts,",
        f"            slice_s, WK, FN_SET, FN_STEP, FN_GET, FN_MOVE{', FN_CLOCK, clk_id' if clocked else ''}"
        f"{', ' + args if args else ''}):",
        "    N = Y.shape[0]",
        "    n_in = in_slots.shape[0]",
        "    u_stride = U.shape[1] * 8",
        "    y_stride = Y.shape[1] * 8",
        "    B = stage.shape[1]",
    ]
    if clocked:
        lines += ["    ts_p = ts.ctypes.data",
                  "    FN_CLOCK(clk_id, ts_p)",
                  "    entry = ts[0] + ts[1] * 1e-9",
                  "    last = entry"]
    # the blocks' work vectors, views of one scratch array made once per call (the loop is compiled
    # without numba's reference counting, so it allocates nothing itself)
    at = 0
    for b, (n_in_b, n_out_b, x0, nx, *_rest) in enumerate(layout):
        for name, size in ((f"u{b}", n_in_b), (f"y{b}", n_out_b), (f"dx{b}", nx), (f"x{b}", nx)):
            lines.append(f"    {name} = WK[{at}:{at + max(size, 1)}]")
            at += max(size, 1)
    lines += [
        "    while True:",
        "        t = t0 + k * h",
        "        for i in range(N):",
        "            if not alive[i]:",
        "                continue",
        "            for j in range(n_out):",
        "                v = Y[i, j]",
        "                S[i, j] = v",
        "                if not (abs(v) <= bound):",
        "                    return k, r, q, 0",
        "        for i in range(N):",
        "            if not alive[i]:",
        "                continue",
    ]
    for b, (n_in_b, n_out_b, x0, nx, ins, outs, constrained) in enumerate(layout):
        for m, s in enumerate(ins):
            lines.append(f"            u{b}[{m}] = S[i, {s}]")
        lines.append(f"            step{b}(t, h, X[i, {x0}:{x0 + nx}], u{b}, P{b}[i], y{b}, dx{b})")
        for m, s in enumerate(outs):
            lines.append(f"            S[i, {s}] = y{b}[{m}]")
        if nx:
            for m in range(nx):
                lines.append(f"            XN[i, {x0 + m}] = X[i, {x0 + m}] + h * dx{b}[{m}]")
            if constrained:
                lines.append(f"            constrain{b}(XN[i, {x0}:{x0 + nx}], P{b}[i])")
            # the interpreted check: isfinite(sum(states)), summed from 0 in declared order
            lines.append("            acc = 0.0")
            for m in range(nx):
                lines.append(f"            acc = acc + XN[i, {x0 + m}]")
            lines += ["            if not np.isfinite(acc):", "                return k, r, q, 0"]
    # every block output finite: the interpreted loop stops a run whose diagnostic (a block output no
    # plant input reads) becomes non-finite, so such a step goes back to it (plant inputs among these
    # are checked again there; handing back more steps than needed only costs time)
    outs_all = [s for (_, _, _, _, _, outs, _) in layout for s in outs]
    if outs_all:
        lines.append("            acc = 0.0")
        lines += [f"            acc = acc + (S[i, {s}] - S[i, {s}])" for s in outs_all]  # no overflow of finite ones
        lines += ["            if not np.isfinite(acc):", "                return k, r, q, 0"]
    lines += [
        "            if k < n_steps and n_in:",
        "                acc = 0.0",
        "                for c in range(n_in):",
        "                    acc = acc + S[i, in_slots[c]]",
        "                if not np.isfinite(acc):",
        "                    return k, r, q, 0",
        # nothing stops an instance at step k: commit it
        "        for i in range(N):",
        "            if alive[i]:",
        "                for m in range(X.shape[1]):",
        "                    X[i, m] = XN[i, m]",
        # the record's staging buffer (pyco.record): a full one goes to each run's own array
        "        if k % dec == 0 or k == n_steps:",
        "            times[r] = t",
        "            for i in range(N):",
        "                stage[i, q, 0] = t",
        "                for c in range(rec_slots.shape[0]):",
        "                    stage[i, q, 1 + c] = S[i, rec_slots[c]]",
        "            r += 1",
        "            q += 1",
        "            if q == B:",
        "                for i in range(N):",
        "                    FN_MOVE(addr[i] + (r - B) * row_bytes, stage_base + i * B * row_bytes, B * row_bytes)",
        "                q = 0",
        "        if k == n_steps:",
        "            return k, r, q, 2",
        "        fails = 0",
        "        for i in range(N):",
        "            if not alive[i]:",
        "                continue",
        "            for c in range(n_in):",
        "                U[i, c] = S[i, in_slots[c]]",
        "            st = 0",
        "            if n_in:",
        "                st = FN_SET(comps[i], in_vr_p, n_in, u_base + i * u_stride)",
        "            if st <= 1:",
        "                st = FN_STEP(comps[i], t, h, 1)",
        "            if st <= 1:",
        "                st = FN_GET(comps[i], out_vr_p, n_out, y_base + i * y_stride)",
        "            status[i] = st",
        "            if st > 1:",
        "                fails += 1",
    ]
    if clocked:
        # the interpreted loop's charging (batch._charge), every 8 steps: each running instance its share
        lines += [
            "        if fails:",
            "            return k, r, q, 1",
            "        if (k & 7) == 0:",
            "            FN_CLOCK(clk_id, ts_p)",
            "            now = ts[0] + ts[1] * 1e-9",
            "            n_alive = 0",
            "            for i in range(N):",
            "                if alive[i]:",
            "                    n_alive += 1",
            "            over = False",
            "            if timed and n_alive:",
            "                share = (now - last) / n_alive",
            "                for i in range(N):",
            "                    if alive[i]:",
            "                        charged[i] += share",
            "                        if charged[i] > limit:",
            "                            over = True",
            "            last = now",
            "            if over or now - entry >= slice_s:",
            "                return k, r, q, 1",
        ]
    else:
        lines += ["        if fails or (timed and (k & 7) == 0):", "            return k, r, q, 1"]
    lines += ["        k += 1"]
    return "\n".join(lines) + "\n"


def _inlined(fn: Callable) -> Callable:
    import numba

    py = getattr(fn, "py_func", fn)  # an @njit dispatcher, or a plain function to compile
    return numba.njit(inline="always")(py)


def cache_dir() -> Path | None:
    """Where compiled loops are kept between processes: ``lockstep/`` in pyco's private cache
    (:func:`pyco.fmi.private_cache_dir`: ``$PYCO_CACHE_DIR``, else ``~/.cache/pyco``), or None
    when there is none to use (then loops compile in memory, as without a cache).

    None when it cannot be created or written, or belongs to someone else; a ``lockstep/`` that
    others could write into is emptied first (what sits in it could have been planted, and numba's
    cache files are pickles with machine code).
    """
    from .fmi import private_cache_dir

    try:
        root = private_cache_dir()
        own = root / "lockstep"
        for d in (own, own / "__pycache__"):
            if not d.exists():
                continue
            if d.stat().st_uid != os.getuid():
                return None  # someone else's: neither used nor deleted (private_cache_dir refuses it too)
            if d.is_symlink() or d.stat().st_mode & 0o022:  # ours, but not only ours to write into
                if own.is_symlink():
                    own.unlink()
                else:
                    shutil.rmtree(own)
                break
        path = private_cache_dir("lockstep", "__pycache__").parent  # numba writes into __pycache__, made 0700 here
        return path if os.access(path / "__pycache__", os.W_OK) else None
    except OSError:  # PermissionError included: never load machine code from a directory others control
        return None


_PLAIN = (bool, int, float, complex, str, bytes, type(None))


def _code_parts(code: types.CodeType, names: set) -> list:
    """A code object as text that is the same in every process for the same code (not ``marshal``,
    whose reference flags follow reference counts); collects the global names it reads."""
    parts = [code.co_code.hex(), repr(code.co_varnames), repr(code.co_freevars), repr(code.co_cellvars), repr(code.co_names),
             repr((code.co_argcount, code.co_posonlyargcount, code.co_kwonlyargcount, code.co_flags)),
             getattr(code, "co_exceptiontable", b"").hex()]
    names.update(code.co_names)
    for c in code.co_consts:
        if isinstance(c, types.CodeType):
            parts += _code_parts(c, names)
        elif isinstance(c, frozenset):  # its repr's order follows string hashing, which varies per process
            parts.append(repr(sorted(map(repr, c))))
        else:
            parts.append(repr(c))
    return parts


def _fingerprint(fn, _seen: frozenset = frozenset()) -> str | None:
    """What decides the machine code a kernel function puts into the loop, taken from the function
    this process actually compiles (its code, its closure, the globals it reads), not from files on
    disk, which may have changed since they were imported; or None when that cannot be told (then
    its loops are compiled in memory only, as without a cache).

    numba freezes a kernel's globals, closure values and defaults into the code, so they are part
    of it: plain values by value, other compiled functions by their own fingerprint (with their
    options), numpy and math by name (numba implements their functions itself; their versions are
    in the loop's key). Anything else (an array, another module, an object, a fixed signature,
    fastmath) makes the kernel uncacheable. Only pyco's own kernels are fingerprinted: numba
    freezes a global when it compiles the function that reads it, which for a helper compiled
    earlier, or a second signature compiled later, is not when the loop is fingerprinted; a user's
    kernel that changes a global at run time would be cached under the wrong value. pyco's kernels
    read no global but numpy.
    """
    py = getattr(fn, "py_func", fn)
    code = getattr(py, "__code__", None)
    module = getattr(py, "__module__", None) or ""
    if code is None or id(py) in _seen or not _pyco_function(py):
        return None  # not a Python function, a recursion numba would refuse anyway, or not pyco's
    options = getattr(fn, "targetoptions", {})
    plain = set(options) <= {"inline", "nopython", "boundscheck"} and options.get("boundscheck") is None \
        and options.get("nopython", True) is True
    if hasattr(fn, "py_func") and (not getattr(fn, "_can_compile", True) or not plain):
        return None  # a signature fixed at decoration, or options (fastmath, error model) that change the code
    seen = _seen | {id(py)}
    names: set = set()
    parts = [module, py.__qualname__, repr(sorted(options.items())), *_code_parts(code, names)]

    def value(v) -> str | None:
        if type(v) in _PLAIN:
            return repr(v)
        if isinstance(v, types.ModuleType):
            return v.__name__ if v.__name__ in ("numpy", "math") else None
        if hasattr(v, "py_func"):  # a numba dispatcher
            return _fingerprint(v, seen)
        return None

    kwdefaults = sorted((py.__kwdefaults__ or {}).items())
    parts.append(repr([k for k, _ in kwdefaults]))
    for default in (*(py.__defaults__ or ()), *(v for _, v in kwdefaults)):  # frozen like globals
        v = value(default)
        if v is None:
            return None
        parts.append(f"default={v}")
    for cell, name in zip(py.__closure__ or (), code.co_freevars):
        v = value(cell.cell_contents)
        if v is None:
            return None
        parts.append(f"{name}={v}")
    env = getattr(py, "__globals__", {})
    for name in sorted(names):
        if name in env:  # a global it reads (names it reads as attributes, np.sin's sin, are not globals)
            v = value(env[name])
            if v is None:
                return None
            parts.append(f"{name}={v}")
    return hashlib.sha256("\0".join(parts).encode()).hexdigest()


def _cached_source(source: str, kernels: Sequence[Kernel]) -> Path | None:
    """The file the loop's source is kept in for numba's on-disk cache, written if new; None: no cache.

    The file's name is a hash of everything the compiled loop depends on beyond its own text
    (the kernels' fingerprints, how this module compiles, numba, llvmlite, numpy, Python and the
    ``NUMBA_*`` settings), since numba's cache notices a change of the cached function's own file
    only. The file is never rewritten on purpose: numba's cache entry holds its modification time.
    """
    import llvmlite
    import numba

    root = cache_dir()
    if root is None:
        return None
    parts = [source, _LOOP_FORMAT, numba.__version__, llvmlite.__version__, np.__version__, sys.version,
             repr(sorted((k, v) for k, v in os.environ.items() if k.startswith("NUMBA_"))),
             # numba's settings however they were made (environment, .numba_config.yaml, code)
             repr(sorted((k, v) for k, v in vars(numba.config).items() if k.isupper() and type(v) in _PLAIN))]
    for k in kernels:
        for fn in (k.step, k.constrain):
            if fn is not None:
                fp = _fingerprint(fn)
                if fp is None:
                    return None
                parts.append(fp)
    path = root / f"loop_{hashlib.sha256(chr(0).join(parts).encode()).hexdigest()[:40]}.py"
    if path.exists():
        _mark_used(path)
        return path
    tmp = None
    try:
        fd, tmp = tempfile.mkstemp(dir=root, prefix=".loop-", suffix=".part")
        with os.fdopen(fd, "w") as f:
            f.write(source)
        os.replace(tmp, path)  # whole or not at all, whoever else writes the same file now
    except OSError:  # a full disk: compiled in memory, as without a cache
        if tmp is not None:
            Path(tmp).unlink(missing_ok=True)
        return None
    prune_cache(root, keep=path)
    return path


CACHE_LOOPS = 200  # loops kept on disk (each about 0.3 MB with numba's files), the most recently used
CACHE_GRACE = 3600.0  # seconds: a loop used this recently is never removed (another process may be loading it)


def _mark_used(path: Path) -> None:
    # the access time says when a loop was last used (set here: mounts may not update it); the
    # modification time must stay, numba's index records it and would take the loop for changed
    try:
        st = path.stat()
        os.utime(path, (time.time(), st.st_mtime))
    except OSError:
        pass


def prune_cache(root: Path, keep: Path | None = None, limit: int = CACHE_LOOPS, grace: float = CACHE_GRACE) -> list[Path]:
    """Remove the least recently used loops beyond ``limit`` from the cache ``root`` (each loop's
    source and numba's files for it); returns the sources removed.

    Every new numba, numpy, Python or kernel version writes loops of its own, so without this the
    cache only grows. A loop used in the last ``grace`` seconds, and ``keep``, are never removed.

    Parameters
    ----------
    root:
        The cache directory (:func:`cache_dir`).
    keep:
        A loop to keep whatever its age (the one just written).
    limit:
        How many loops to keep at most (more only while they are in their grace period).
    grace:
        Seconds since a loop's last use within which it is kept.
    """
    now = time.time()
    loops = []
    for src in root.glob("loop_*.py"):
        try:
            loops.append((src.stat().st_atime, src))
        except OSError:  # removed by another process meanwhile
            continue
    loops.sort(reverse=True)
    removed = []
    for used, src in loops[limit:]:
        if src == keep or now - used < grace:
            continue
        try:  # once more just before: another process may have taken it since the listing
            if now - src.stat().st_atime < grace:
                continue
        except OSError:
            continue
        for f in [src, *(root / "__pycache__").glob(f"{src.stem}.*")]:
            f.unlink(missing_ok=True)
        removed.append(src)
    return removed


def _compile(layout, kernels: Sequence[Kernel], clocked: bool) -> tuple[Callable, tuple]:
    """The loop for this layout and these kernels (compiled lazily by numba) and its key in ``_LOOPS``."""
    import numba

    key = (layout, tuple((k.step, k.constrain) for k in kernels), clocked)
    loop = _LOOPS.get(key)
    if loop is None:
        # the FMU's functions, memmove and the clock are arguments (their addresses differ between
        # FMUs and processes), so one loop serves every plant of this layout
        env = {"np": np}
        for b, k in enumerate(kernels):
            # inlined into the loop (numba IR inlining): a call per instance and step otherwise costs
            # about a third of the ARSMC-FBL kernel's own work (array arguments, reference counts)
            env[f"step{b}"] = _inlined(k.step)
            env[f"constrain{b}"] = _inlined(k.constrain) if k.constrain is not None else None
        source = _source(layout, clocked)
        path = _cached_source(source, kernels)
        if path is not None:
            # a module numba can find again by name: its cache records where the loop's globals live
            module = types.ModuleType(f"pyco_lockstep_{path.stem}")
            module.__file__ = str(path)
            module.__dict__.update(env)
            sys.modules[module.__name__] = module
            env = module.__dict__
        exec(compile(source, str(path) if path is not None else f"<pyco.lockstep loop {len(_LOOPS)}>", "exec"), env)
        # without NRT: the per-instance array views (a block's states, its parameter row) otherwise
        # take an atomic reference-count increment and decrement each, which measured 40 % of a
        # worker's time at N = 100 (perf: NRT_incref/NRT_decref); the loop allocates nothing.
        # cache: a later process loads the machine code (about 0.1 s) instead of compiling it (2 s)
        try:
            loop = numba.njit(_nrt=False, cache=path is not None)(env["advance"])
        except RuntimeError:  # the source went meanwhile (another process pruned the cache): no locator
            loop, path = numba.njit(_nrt=False)(env["advance"]), None
        if path is not None and not _caches_in(loop, path.parent / "__pycache__"):
            # numba chose another place ($NUMBA_CACHE_DIR, or a fallback for an unwritable one):
            # not one pyco checked, so no cache rather than machine code from there
            loop = numba.njit(_nrt=False)(env["advance"])
        _LOOPS[key] = loop
    return loop, key


def _pyco_function(fn) -> bool:
    module = getattr(getattr(fn, "py_func", fn), "__module__", None) or ""
    return module == "pyco" or module.startswith("pyco.")


def _trusted(block, kernel: Kernel) -> bool:
    """A block of pyco's own with pyco's own kernel (the tests hold those to the block's Python)."""
    return (_pyco_function(type(block)) and getattr(block, "lockstep_kernel", None) is None
            and _pyco_function(kernel.step) and (kernel.constrain is None or _pyco_function(kernel.constrain)))


def _caches_in(loop, where: Path) -> bool:
    """Whether numba keeps ``loop``'s cache in ``where`` (False if it cannot be told)."""
    try:
        return Path(loop._cache._cache_path).resolve() == where.resolve()
    except (AttributeError, TypeError, OSError):  # numba's internals moved: no cache, to be safe
        return False


@dataclass
class CompiledLoop:
    """The compiled loop bound to one batch's blocks, wiring, settings and stepper."""

    blocks: Sequence
    wiring: object
    settings: object
    stepper: object
    kernels: list[Kernel]
    _x0: list[int] = field(default_factory=list)

    def __post_init__(self) -> None:
        w, st = self.wiring, self.stepper
        layout, x0 = [], 0
        for b, k in zip(w.order, self.kernels):
            blk = self.blocks[b]
            nx = len(blk.states)
            self._x0.append(x0)
            layout.append((len(w.block_in[b]), len(w.block_out[b]), x0, nx, tuple(w.block_in[b]), tuple(w.block_out[b]),
                           k.constrain is not None))
            x0 += nx
        self.n_x = x0
        self.layout = tuple(layout)
        # which kernels check_kernels compares with their block (not pyco's own), once per batch
        self._unchecked = [not _trusted(self.blocks[b], k) for b, k in zip(w.order, self.kernels)]
        clock = _clock()
        self.clocked = clock is not None  # the loop charges the wall clock itself (else Python, every 8 steps)
        self._fns = (*_fmi_functions(st.instances[0]._lib), _memmove(), *(clock or ()))
        self._loop, self._key = _compile(self.layout, self.kernels, self.clocked)
        self._ts = np.zeros(2, dtype=np.int64)  # struct timespec {time_t tv_sec; long tv_nsec;} on LP64
        self._wk = np.zeros(sum(max(a, 1) + max(b, 1) + 2 * max(nx, 1) for a, b, _, nx, *_ in self.layout))
        n = st.n
        self.S = np.zeros((n, len(w.signals)))
        self.X = np.zeros((n, x0))  # C-contiguous (a sliced wider array would compile to strided access)
        self.XN = np.zeros_like(self.X)
        self.comps = np.array([inst._component for inst in st.instances], dtype=np.int64)
        self.in_slots = np.array([s for s, _ in w.plant_inputs], dtype=np.int64)
        self.in_vr = st._in_vr[: st.n_in].copy()
        self.out_vr = st._out_vr[: st.n_out].copy()

    def check_kernels(self, t: float, sig: list, states: dict, alive: np.ndarray) -> None:
        """Raise :class:`KernelMismatch` if a kernel that is not pyco's own gives other outputs,
        state derivatives or constrained states than its block's Python methods at this point.

        Called by the batch master before each call of the loop (its start, and every
        :data:`SLICE` seconds): each instance still running, at time ``t``, from the plant's
        outputs it last read and the blocks' states (``states``, the batch master's), each block
        fed the Python outputs of the blocks before it; ``sig`` gives the plant parameters read.
        Nothing of the run changes (the values are computed apart and dropped). pyco's own blocks
        with pyco's own kernels are held to their Python by the tests and not checked here.

        Parameters
        ----------
        t:
            The time of the step about to be taken.
        sig:
            The batch master's signal values, by slot (only the plant parameters' slots are read).
        states:
            The blocks' states, by block index: lists of ``(N,)`` arrays.
        alive:
            Which instances are still running.
        """
        w, h = self.wiring, self.settings.step
        todo = self._unchecked
        if not any(todo) or not alive.any():
            return
        values = list(sig)
        y = self.stepper.y
        for j in range(w.n_out):
            values[j] = y[:, j].astype(float)
        n = len(alive)
        rows = np.nonzero(alive)[0]
        for b, k, check in zip(w.order, self.kernels, todo):
            blk = self.blocks[b]
            xb = [np.asarray(x, float) for x in states.get(b, ())]
            u = [np.broadcast_to(np.asarray(values[s], float), (n,)) for s in w.block_in[b]]
            # the block's Python on arrays, as the interpreted loop calls it: an exception it raises
            # (a scalar-only law) goes to the caller, never a kernel run unchecked (a runner then
            # runs each run alone, on the block's Python)
            with np.errstate(all="ignore"):
                out = [np.broadcast_to(np.asarray(v, float), (n,))
                       for v in blk._check("outputs", blk._outputs(t, list(xb), list(u)), blk.outputs)]
                dx = [np.broadcast_to(np.asarray(v, float), (n,))
                      for v in blk._check("state derivatives", blk._derivatives(t, list(xb), list(u)), blk.states)] \
                    if blk.states else []
                nxt = [x + h * d for x, d in zip(xb, dx)]
                if blk.states and k.constrain is not None:
                    nxt = [np.broadcast_to(np.asarray(v, float), (n,)) for v in blk._check("states", blk._constrain(nxt),
                                                                                          blk.states)]
            for j, v in zip(w.block_out[b], out):
                values[j] = v
            if not check:
                continue
            names = [*(f"output {o!r}" for o in blk.outputs), *(f"derivative of state {x!r}" for x in blk.states),
                     *(f"state {x!r} after the Euler step and _constrain" for x in (blk.states if k.constrain else ()))]
            for i in rows:
                ky, kdx = np.full(len(out), np.nan), np.full(len(xb), np.nan)  # an output the kernel leaves unwritten shows
                kx = np.array([x[i] for x in xb])
                with np.errstate(all="ignore"):
                    k.step(t, h, kx, np.array([v[i] for v in u]), k.params[i], ky, kdx)
                    kn = kx + h * kdx
                    if k.constrain is not None and len(kn):
                        k.constrain(kn, k.params[i])
                mine = [*ky, *kdx, *(kn if k.constrain else ())]
                theirs = [*(v[i] for v in out), *(v[i] for v in dx), *(v[i] for v in (nxt if k.constrain else ()))]
                for name, a, c in zip(names, mine, theirs):
                    same = (np.isnan(a) and np.isnan(c)) or a == c or abs(a - c) <= KERNEL_ATOL + KERNEL_RTOL * max(abs(a), abs(c))
                    if not same:
                        raise KernelMismatch(
                            f"{blk.name}'s lockstep kernel disagrees with the block's Python at t = {t:.6g} (run {i} of "
                            f"the batch): {name} is {float(a)!r} from the kernel and {float(c)!r} from the block; fix the kernel "
                            "(docs/lockstep.md, \"Writing a kernel\") or remove it to run the block interpreted")

    def last_reading(self) -> float:
        """The compiled loop's last clock reading (s, the clock of ``time.perf_counter``)."""
        return float(self._ts[0]) + float(self._ts[1]) * 1e-9

    def signature(self, alive, rec, times, rec_slots, n_steps, charged) -> tuple:
        """The numba types of the loop's arguments for this batch."""
        import numba

        return tuple(numba.typeof(a) for a in self._arguments(0, 0, alive, rec, times, rec_slots, n_steps, charged))

    def needs_compile(self, sig: tuple) -> bool:
        """Whether the loop has no machine code for ``sig`` yet (the first batch of a layout in a
        process, or new argument types: an int start time, say)."""
        return sig not in self._loop.overloads

    def _arguments(self, k, r, alive, rec, times, rec_slots, n_steps, charged) -> tuple:
        # ``rec``: the batch's :class:`pyco.record.BatchRecord` (its staging buffer and the runs' addresses)
        s0, st = self.settings, self.stepper
        limit = s0.wall_clock_limit
        return (k, r, n_steps, s0.start_time, s0.step, float(s0.bound), s0.decimation,
                limit is not None, st.y, self.S, self.X, self.XN, alive, st.u, st.status,
                self.comps, st.n_out, st.u.ctypes.data, st.y.ctypes.data, self.in_vr.ctypes.data,
                self.out_vr.ctypes.data, self.in_slots,
                np.asarray(rec_slots, dtype=np.int64), rec.stage, rec.staged, rec.stage.ctypes.data, rec.addresses,
                rec.row_bytes, times, charged,
                float("inf") if limit is None else float(limit), self._ts, SLICE, self._wk, *self._fns,
                *[kk.params for kk in self.kernels])

    def compile(self, sig: tuple) -> None:
        """Compile (or load from the disk cache) the loop for ``sig`` now, without running it (numba
        compiles on the first call otherwise: inside a run, where a wall-clock limit would count it,
        and where a failing cache would fail the batch)."""
        import numba

        try:
            self._loop.compile(sig)
        except numba.core.errors.NumbaError:
            # a kernel that allocates (np.empty, a temporary array) needs numba's reference
            # counting: the same loop with it, slower per step but the same results
            self._loop = _LOOPS[self._key] = numba.njit(self._loop.py_func)
            self._loop.compile(sig)
        except Exception:  # noqa: BLE001 -- the disk cache failed (a full disk, a corrupt entry)
            if self._loop._cache.__class__.__name__ == "NullCache":
                raise  # not the cache: a real error
            self._loop = _LOOPS[self._key] = numba.njit(_nrt=False)(self._loop.py_func)
            self.compile(sig)

    def advance(self, k: int, r: int, sig: list, states: dict, alive: np.ndarray, rec, times: np.ndarray,
                rec_slots: Sequence[int], n_steps: int, charged: np.ndarray) -> tuple[int, int, int]:
        """Run steps from ``k`` until one of :data:`BEFORE`, :data:`AFTER`, :data:`DONE`; returns (k, r, phase).

        ``sig`` (for the plant parameters read), ``states`` (the blocks' state arrays, updated
        here), ``alive``, ``rec``/``times`` (the :class:`pyco.record.BatchRecord` and the times,
        from row ``r``; its ``staged`` count is updated here) and ``charged`` (each
        instance's share of the wall clock, charged here from the call on when :attr:`clocked`)
        are the batch master's own.
        """
        w, st = self.wiring, self.stepper
        for slot, _ in w.param_reads:
            self.S[:, slot] = sig[slot]
        for b, x0 in zip(w.order, self._x0):
            for m, x in enumerate(states.get(b, ())):
                self.X[:, x0 + m] = x
        self.XN[:] = self.X
        st.active[:] = alive
        k, r, rec.staged, phase = self._loop(*self._arguments(k, r, alive, rec, times, rec_slots, n_steps, charged))
        for b, x0 in zip(w.order, self._x0):
            if b in states:
                states[b][:] = [self.X[:, x0 + m].copy() for m in range(len(states[b]))]
        if phase == AFTER:
            self._after_step()
        return int(k), int(r), int(phase)

    def _after_step(self) -> None:
        """What :meth:`pyco.fmi.BatchStepper.step` does after its compiled call, for the same statuses."""
        st = self.stepper
        failed = (st.status > 1) & (st.active != 0)
        st.failures = int(failed.sum())
        for i in np.nonzero((st.status == 2) & (st.active != 0))[0]:
            t_end = st.instances[i].terminated_at()
            if t_end is not None:
                st.terminated[i] = t_end
                st.y[i, : st.n_out] = st.instances[i].get_real([int(v) for v in self.out_vr])
        st._deactivate_failed()


