"""Progress of long work on stderr, by tqdm (a well-kept progress bar: notebook-aware through
``tqdm.auto``). The command line shows it only on a terminal, only for work that runs past
about 2 s (tqdm's ``delay``) and never with ``--quiet``; the Python API when asked
(``progress=True``)."""

from __future__ import annotations

import sys
from types import TracebackType
from typing import Any

#: Work shorter than this shows no bar (s).
DELAY = 2.0


def terminal(quiet: bool = False) -> bool:
    """Whether the command line shows progress: stderr is a terminal and not ``--quiet``."""
    try:
        return sys.stderr.isatty() and not quiet
    except (AttributeError, ValueError):
        return False


class Progress:
    """A bar of ``total`` steps (stages or items) when ``enabled``, else nothing; tqdm when
    it is installed, else a line per stage on a terminal's stderr.

    ``stage(text)`` names the step that starts and counts the one before as done;
    ``advance(k)`` counts ``k`` items."""

    def __init__(self, total: int, desc: str, enabled: bool, unit: str = "step", delay: float = DELAY) -> None:
        self.enabled = bool(enabled)
        self.bar: Any = None
        self.started = False
        if not self.enabled:
            return
        try:
            from tqdm.auto import tqdm

            self.bar = tqdm(total=total, desc=desc, unit=unit, delay=delay, file=sys.stderr, leave=False,
                            dynamic_ncols=True)
        except ImportError:
            self.bar = None
        self.desc = desc

    def stage(self, text: str) -> None:
        if not self.enabled:
            return
        if self.bar is None:
            print(f"  {self.desc}: {text}", file=sys.stderr, flush=True)
            return
        if self.started:
            self.bar.update(1)
        self.started = True
        self.bar.set_postfix_str(text, refresh=True)

    def advance(self, k: int = 1) -> None:
        if self.bar is not None:
            self.bar.update(k)

    def close(self) -> None:
        if self.bar is not None:
            if self.started:
                self.bar.update(1)
            self.bar.close()
            self.bar = None

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, kind: type[BaseException] | None, value: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()
