"""Evaluation strategies for batches of runs, one module each, behind one interface.

``run_many(specs, runner)`` takes a runner the way pymoo's problems take an evaluator: the study
decides where runs happen, the master and the specifications stay the same.
"""

from __future__ import annotations

from typing import Sequence

from ..result import Result
from .base import PlantCache, Runner, RunSpec, execute
from .processes import ProcessRunner
from .serial import SerialRunner

__all__ = ["RunSpec", "Runner", "SerialRunner", "ProcessRunner", "DaskRunner", "PlantCache", "execute",
           "run_many", "make_runner", "runner_choice", "check_scheduler"]


def __getattr__(name: str):
    if name == "DaskRunner":  # dask is an optional extra
        from .dask import DaskRunner

        return DaskRunner
    raise AttributeError(name)


def check_scheduler(address: str) -> None:
    """Raise ValueError (one line) unless ``address`` can name a Dask scheduler (``tcp://host:port``,
    ``host:port``, ...) and dask.distributed is installed; whether one answers there is the
    connection's business.

    Parameters
    ----------
    address:
        The scheduler's address, as given on a command line.
    """
    try:
        from distributed.comm.addressing import parse_address, parse_host_port
    except ImportError:
        raise ValueError("--scheduler needs dask.distributed: pip install 'pyco[dask]'") from None
    try:
        scheme, location = parse_address(address)
        if scheme in ("tcp", "tls"):
            parse_host_port(location)
    except ValueError as exc:
        raise ValueError(f"--scheduler {address!r} is not a scheduler address (tcp://host:port): {exc}") from None


def runner_choice(workers: int | None, scheduler: str | None, default: int) -> int | None:
    """The local worker count a command line's ``--workers`` and ``--scheduler`` ask for, checked;
    None when a Dask cluster runs the work. Raises ValueError (one line) for a count below 1, for
    both options at once (the cluster's own workers run the study, so the count would be silently
    unused) and for a scheduler address that cannot be one.

    Parameters
    ----------
    workers:
        ``--workers`` as given, None when not given.
    scheduler:
        ``--scheduler`` as given, None when not given.
    default:
        The count when neither is given.
    """
    if scheduler is not None:
        if workers is not None:
            raise ValueError("--workers and --scheduler exclude each other: the cluster's own workers run the "
                             "study; drop --workers")
        check_scheduler(scheduler)
        return None
    if workers is not None and workers < 1:
        raise ValueError(f"--workers must be at least 1, got {workers}")
    return default if workers is None else workers


def make_runner(workers: int | None = 1, scheduler: str | None = None, isolate: bool = False) -> Runner:
    """The runner a command line asks for: ``--scheduler`` (Dask), ``--workers N`` (processes), else serial.

    Parameters
    ----------
    workers:
        Local worker processes (None: 1); 1 runs in this process unless ``isolate`` (ignored with a
        scheduler).
    scheduler:
        A Dask scheduler's address (takes precedence).
    isolate:
        Run in worker processes even for ``workers=1``, so a crashing or hanging FMU fails its
        run, not the caller (what studies want).
    """
    if scheduler:
        check_scheduler(scheduler)
        from .dask import DaskRunner

        return DaskRunner(address=scheduler)
    workers = 1 if workers is None else workers
    if workers < 1:
        raise ValueError(f"--workers must be at least 1, got {workers}")
    if workers > 1 or isolate:
        return ProcessRunner(workers=workers)
    return SerialRunner()


def run_many(specs: Sequence[RunSpec], runner: Runner | None = None, progress: bool | None = None) -> list[Result]:
    """Run a batch of specifications; results in the same order.

    Parameters
    ----------
    specs:
        The runs.
    runner:
        Where to run them (default: a :class:`SerialRunner`, closed afterwards).
    progress:
        Show a progress bar (default: for batches of more than one run).
    """
    if runner is None:
        with SerialRunner() as serial:
            return serial.run(specs, progress)
    return runner.run(specs, progress)
