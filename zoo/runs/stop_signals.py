"""SIGINT and SIGTERM as requests to stop, in a run and in a sweep's worker processes.

A sweep's workers start with both signals blocked (the mask survives the spawn's exec), so a
stop that comes while a worker boots waits, pending, instead of killing it mid-import (which
read as a worker that died, and was retried). A run that can stop cleanly listens with
`listening_for_stops`: its handler goes in first, then the signals are unblocked, so a pending
stop reaches it at once; on leaving, the handlers and the mask are restored.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Callable, Iterator
from typing import Any

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


@contextlib.contextmanager
def stop_signals_blocked() -> Iterator[None]:
    """SIGINT and SIGTERM blocked in this thread (and in processes started meanwhile); a signal
    that comes is delivered when the block ends."""
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, STOP_SIGNALS)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)


def pending_stop() -> int | None:
    """A stop signal that is blocked and waiting, None if none."""
    pending = signal.sigpending() & set(STOP_SIGNALS)
    return int(min(pending)) if pending else None


@contextlib.contextmanager
def listening_for_stops(handler: Callable[[int, Any], None]) -> Iterator[None]:
    """`handler(signum, frame)` for SIGINT and SIGTERM, then both unblocked (only the main thread
    may install handlers; elsewhere nothing changes)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {signum: signal.signal(signum, handler) for signum in STOP_SIGNALS}
    mask = signal.pthread_sigmask(signal.SIG_UNBLOCK, STOP_SIGNALS)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, mask)
        for signum, old in previous.items():
            signal.signal(signum, old)
