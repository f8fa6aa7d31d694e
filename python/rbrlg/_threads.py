"""Work on worker threads beside the caller's: the extension releases the GIL, so one
thread's Python runs while another's kernels do (``analyze`` and the health check of a
short record run independent steps this way, with the numbers of the steps in turn)."""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any, TypeVar, cast

#: Records shorter than this (samples) run their independent steps beside each other;
#: longer ones in turn, where each step is interruptible on its own (the extension's
#: kernels poll Ctrl-C from 2^20 samples up).
BESIDE_MAX = 1 << 20

_T = TypeVar("_T")
_POOL: tuple[int, Any] | None = None  # (the process it was made in, the pool)


def beside(f: Callable[..., _T], *args: Any, **kwargs: Any) -> Callable[[], _T]:
    """``f(*args, **kwargs)`` started on a worker thread; the returned callable waits for
    its result or raises its error (Ctrl-C still reaches the waiting caller)."""
    global _POOL
    if _POOL is None or _POOL[0] != os.getpid():
        # (a forked child inherits the pool but not its threads: a new one there)
        from concurrent.futures import ThreadPoolExecutor

        _POOL = (os.getpid(), ThreadPoolExecutor(max_workers=4, thread_name_prefix="rbrlg"))
    future = _POOL[1].submit(f, *args, **kwargs)
    return lambda: cast(_T, future.result())


def in_turn(f: Callable[..., _T], *args: Any, **kwargs: Any) -> Callable[[], _T]:
    """``beside``'s contract, the work done when its result is asked for."""
    return lambda: f(*args, **kwargs)


def maybe_beside(size: int, f: Callable[..., _T], *args: Any, **kwargs: Any) -> Callable[[], _T]:
    """``beside`` for work on fewer than ``BESIDE_MAX`` samples, else ``in_turn``."""
    return (beside if size < BESIDE_MAX else in_turn)(f, *args, **kwargs)
