"""A polite stop for long runs: SIGTERM (or Ctrl-C) asks the training loop to finish its iteration, write
its last checkpoint and exit, instead of dying mid-interval and losing the iterations since the last one."""

from __future__ import annotations

import signal
import sys
import threading
from types import FrameType, TracebackType


class StopRequested(SystemExit):
    """Raised by the training loop after it saved ``last.pt`` on a signal (exit status 128 + its number, as a
    kill: 143 for SIGTERM, 130 for Ctrl-C)."""

    def __init__(self, signum: int):
        super().__init__(128 + signum)
        self.signum = signum


class GracefulStop:
    """While entered (in the main thread), a first SIGTERM or SIGINT sets :attr:`signum` and returns; a second
    one acts as without it (kills, or raises KeyboardInterrupt). Elsewhere (a worker thread, where Python allows
    no handler) it does nothing."""

    def __init__(self, signums: tuple[int, ...] = (signal.SIGTERM, signal.SIGINT)):
        self.signums = signums
        self.signum: int | None = None
        self._previous: dict[int, object] = {}

    @property
    def requested(self) -> bool:
        """Whether a stop was asked for."""
        return self.signum is not None

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        self.signum = signum
        self._restore()  # the next signal, of either kind, acts as without this
        print("soonav: stopping after this iteration (its checkpoint kept); again to stop at once", file=sys.stderr)

    def __enter__(self) -> GracefulStop:
        if threading.current_thread() is threading.main_thread():
            for s in self.signums:
                if signal.getsignal(s) is not signal.SIG_IGN:  # an ignored one (a background job's Ctrl-C) stays so
                    self._previous[s] = signal.signal(s, self._handle)
        return self

    def _restore(self) -> None:
        for s, previous in self._previous.items():
            signal.signal(s, previous)  # type: ignore[arg-type]
        self._previous.clear()

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None) -> None:
        self._restore()
