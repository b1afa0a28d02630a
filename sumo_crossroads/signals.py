"""SIGINT and SIGTERM as one exception: inside `signals_as_interrupts()` (the CLI runs every
command in it) the first of them raises `Interrupted` (a KeyboardInterrupt) in the main thread,
so that one cleanup path serves both; later signals are ignored while that cleanup (closing SUMO,
writing metrics.json) runs, so that no second signal is needed and none cuts it short."""

from __future__ import annotations

import signal
import threading
from contextlib import contextmanager

from .errors import Interrupted

_received: list[Interrupted] = []


def received() -> Interrupted | None:
    """The Interrupted raised for the first signal inside `signals_as_interrupts`, if any. A
    signal arriving inside C code (an extension module's import, say) can surface as another
    exception: cleanup code asks here whether that exception was really the signal."""
    return _received[0] if _received else None


def interrupt(signum: int = signal.SIGINT) -> Interrupted:
    """The exception to raise for a signal that someone else caught (OSQP's solver catches a
    SIGINT arriving during a solve and only reports it as its status): recorded as if our handler
    had seen it, so that later signals are ignored during the cleanup."""
    if not _received:
        _received.append(Interrupted(signum))
    return _received[0]


@contextmanager
def signals_as_interrupts():
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum, _frame):
        if not _received:
            _received.append(Interrupted(signum))
            raise _received[0]

    saved = {sig: signal.signal(sig, handler) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for sig, old in saved.items():
            signal.signal(sig, old)
        _received.clear()


def exit_status(exc: BaseException) -> int:
    """The shell's status for a process ended by the signal: 130 for SIGINT, 143 for SIGTERM."""
    return 128 + int(getattr(exc, "signum", signal.SIGINT))
