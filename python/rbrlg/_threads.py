"""Work on worker threads beside the caller's: the extension releases the GIL, so one
thread's Python runs while another's kernels do (``analyze`` and the health check run
independent steps this way, with the numbers of the steps in turn).

Ctrl-C reaches only the main thread. A step on a worker therefore watches a flag of its
own (``_rbrlg.Stop``) that its caller sets when it is interrupted while waiting, or gives
the step up (:meth:`Task.cancel`): the step's kernels stop at their next poll, as they do
on Ctrl-C in the main thread."""

from __future__ import annotations

import os
import sys
from collections.abc import Callable
from typing import Any, Generic, TypeVar

from . import _rbrlg

#: Records shorter than this (samples) run their independent steps beside each other,
#: longer ones in turn (0: every record in turn, at less peak memory: 20 against 27 B a
#: sample at 1.2e7 samples, measured). Every step stays interruptible either way.
BESIDE_MAX = sys.maxsize

_T = TypeVar("_T")
_POOL: tuple[int, Any] | None = None  # (the process it was made in, the pool)


class Task(Generic[_T]):
    """A step started by :func:`beside` (or :func:`in_turn`): call it for its result (it
    waits, and raises the step's error); :meth:`cancel` gives it up."""

    def __init__(self, future: Any = None, stop: Any = None, work: Callable[[], _T] | None = None) -> None:
        self._future, self._stop, self._work = future, stop, work

    def __call__(self) -> _T:
        if self._work is not None:
            return self._work()
        try:
            result: _T = self._future.result()
        except BaseException:
            # interrupted while waiting (or the step failed): the step stops too
            self._stop.set()
            raise
        return result

    def cancel(self) -> None:
        """Give the step up: not started, it never runs; running, its kernels stop at their
        next poll (within 50 ms) and its result is dropped."""
        if self._future is not None:
            self._stop.set()
            self._future.cancel()


def _watched(stop: Any, f: Callable[..., _T], args: tuple[Any, ...], kwargs: dict[str, Any]) -> _T:
    _rbrlg.watch(stop)
    try:
        return f(*args, **kwargs)
    finally:
        _rbrlg.watch(None)


def beside(f: Callable[..., _T], *args: Any, **kwargs: Any) -> Task[_T]:
    """``f(*args, **kwargs)`` started on a worker thread (Ctrl-C still reaches the waiting
    caller, and then stops the step)."""
    global _POOL
    if _POOL is None or _POOL[0] != os.getpid():
        # (a forked child inherits the pool but not its threads: a new one there; six
        # workers: an analysis's four early steps and its spike scan at once, and one more)
        from concurrent.futures import ThreadPoolExecutor

        _POOL = (os.getpid(), ThreadPoolExecutor(max_workers=6, thread_name_prefix="rbrlg"))
    stop = _rbrlg.Stop()
    return Task(_POOL[1].submit(_watched, stop, f, args, kwargs), stop)


def in_turn(f: Callable[..., _T], *args: Any, **kwargs: Any) -> Task[_T]:
    """``beside``'s contract, the work done when its result is asked for."""
    return Task(work=lambda: f(*args, **kwargs))


def now(f: Callable[..., _T], *args: Any, **kwargs: Any) -> Task[_T]:
    """``f(*args, **kwargs)`` done at once on this thread, its result (or its error) given
    when asked for: work done while other steps run, its outcome taken in its turn."""
    try:
        value = f(*args, **kwargs)
    except Exception as e:
        error = e

        def fail() -> _T:
            raise error

        return Task(work=fail)
    return Task(work=lambda: value)


def maybe_beside(size: int, f: Callable[..., _T], *args: Any, **kwargs: Any) -> Task[_T]:
    """``beside`` for work on fewer than ``BESIDE_MAX`` samples, else ``in_turn``."""
    return (beside if size < BESIDE_MAX else in_turn)(f, *args, **kwargs)


class Steps:
    """The steps one piece of work started (:meth:`beside`), every one given up when the
    work ends by an error or an interrupt (``with Steps() as steps: ...``)."""

    def __init__(self) -> None:
        self._started: list[Task[Any]] = []

    def beside(self, size: int, f: Callable[..., _T], *args: Any, **kwargs: Any) -> Task[_T]:
        """:func:`maybe_beside`, the step kept to be given up."""
        task = maybe_beside(size, f, *args, **kwargs)
        self._started.append(task)
        return task

    def __enter__(self) -> Steps:
        return self

    def __exit__(self, kind: Any, error: Any, trace: Any) -> None:
        if kind is not None:
            for task in self._started:
                task.cancel()
