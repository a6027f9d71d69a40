"""Independent searches at once on one runner, so that one's Python work overlaps another's runs.

A search through a :class:`~pyco.runners.ProcessRunner` alternates two phases: the workers run a
generation while the main process waits, then the main process ranks the results and builds the
next generation while the workers wait (on Table 2 about a sixth of each generation, with the
wait for the slower worker). Two independent searches (Table 2's two controllers) fill each
other's gaps: each runs in its own thread and calls the shared runner, whose workers take the
calls' chunks in the order they come (:attr:`~pyco.runners.base.Runner.concurrent`). Each search
keeps its own random state (pymoo's per-algorithm generator), so its results do not depend on
the other's timing: they are those of running it alone.

    from pyco.optim.together import run_together
    front_a, front_b = run_together([lambda r: search_a(r), lambda r: search_b(r)], runner)
"""

from __future__ import annotations

import threading
from typing import Callable, Sequence, TypeVar

from ..runners.base import Runner, RunnerClosed

__all__ = ["run_together"]

T = TypeVar("T")


class _Shared(Runner):
    """One search's door to the shared runner: refuses new calls once a sibling search has stopped."""

    def __init__(self, runner: Runner, stopped: threading.Event):
        self._runner = runner
        self._stopped = stopped

    def run(self, specs, progress=None):
        self._check()
        results = self._runner.run(specs, progress)
        self._check()  # a sibling stopped while these ran: no generation beyond that point
        return results

    def _check(self) -> None:
        if self._stopped.is_set():
            raise RunnerClosed("another search of this study stopped, so this one stops too")

    def close(self) -> None:
        pass  # the runner is its owner's to close

    def __getattr__(self, name: str):  # batch_size, n_workers, ...: the shared runner's
        if name.startswith("_"):  # not during copy/unpickling, before _runner exists
            raise AttributeError(name)
        return getattr(self._runner, name)


def run_together(tasks: Sequence[Callable[[Runner], T]], runner: Runner,
                 finish_on: tuple[type[BaseException], ...] = (), at_once: bool = True) -> list[T]:
    """Each ``task(runner_view)`` in its own thread, all sharing ``runner``; their return values in order.

    Parameters
    ----------
    tasks:
        Callables taking the runner to use (a view of ``runner`` that is not to be closed).
    runner:
        The runner they share. If it takes one call at a time (``runner.concurrent`` false), or
        there is only one task, the tasks run one after the other in this thread instead.
    finish_on:
        Exceptions that end only the task raising them (a search's ``--stop-after``): the others
        go on to their own end or exception, and the first such exception is raised here after
        them, unless another one was raised meanwhile (at once or in turn alike).
    at_once:
        False: one after the other in this thread even on a concurrent runner (the same results).

    Any other exception raised in a task, or in this thread while it waits (Ctrl-C, or SIGTERM,
    which :func:`~pyco.optim.session.interrupt_on_sigterm` turns into KeyboardInterrupt), stops the others: their waiting ``run``
    call and any later one raise :class:`~pyco.runners.base.RunnerClosed`, so a generation cut
    short is never taken for a finished one (a checkpoint holds only finished generations). Once
    every thread has ended, the first such exception is raised here.
    """
    if not at_once or len(tasks) < 2 or not getattr(runner, "concurrent", False):
        return _in_turn(tasks, runner, finish_on)
    stopped = threading.Event()
    view = _Shared(runner, stopped)
    results: list = [None] * len(tasks)
    errors: list[BaseException] = []  # in the order they happened: the first is the cause

    def stop() -> None:
        stopped.set()
        runner.cancel()

    def work(i: int) -> None:
        try:
            results[i] = tasks[i](view)
        except BaseException as exc:  # kept for the caller's thread (a thread's own would print a traceback)
            errors.append(exc)
            if not isinstance(exc, finish_on):
                stop()

    threads = [threading.Thread(target=work, args=(i,), name=f"pyco-search-{i}", daemon=True)
               for i in range(len(tasks))]
    started: list[threading.Thread] = []

    def join_all() -> None:
        for t in started:
            while t.is_alive():  # in slices: a signal is handled within one, whichever thread received it
                t.join(0.25)
                if stopped.is_set():  # again: a call that began just as the stop came was not cancelled
                    runner.cancel()

    try:
        for t in threads:
            t.start()
            started.append(t)
        join_all()
    except BaseException:  # this thread interrupted: stop the searches, wait for them, then go on up
        stop()
        join_all()
        raise
    for exc in sorted(errors, key=lambda e: isinstance(e, finish_on)):  # a stopping one first, if any
        raise exc
    return results


def _in_turn(tasks, runner: Runner, finish_on: tuple[type[BaseException], ...]) -> list:
    results, finished = [], None
    for task in tasks:
        try:
            results.append(task(runner))
        except finish_on as exc:  # ends this task only, as at once
            finished = finished or exc
            results.append(None)
    if finished is not None:
        raise finished
    return results
