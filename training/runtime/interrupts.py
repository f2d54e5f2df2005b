"""SIGINT and SIGTERM as exceptions: raised at once (data generation) or at the next safe point (training)."""

from __future__ import annotations

import contextlib
import signal
import threading
from typing import Iterator

SIGNALS = (signal.SIGINT, signal.SIGTERM)


class Interrupted(KeyboardInterrupt):
    """SIGINT or SIGTERM arrived; ``signal_number`` says which (exit status 128 + signal_number)."""

    def __init__(self, signal_number: int, note: str = "") -> None:
        name = signal.Signals(signal_number).name
        super().__init__(f"interrupted by {name}" + (f"; {note}" if note else ""))
        self.signal_number = signal_number


@contextlib.contextmanager
def _handlers(handler) -> Iterator[None]:
    if threading.current_thread() is not threading.main_thread():  # signals reach the main thread only
        yield
        return
    previous = {number: signal.signal(number, handler) for number in SIGNALS}
    try:
        yield
    finally:
        for number, old in previous.items():
            signal.signal(number, old)


@contextlib.contextmanager
def signals_raise() -> Iterator[None]:
    """Within the block, SIGINT and SIGTERM raise :class:`Interrupted` where the main thread is."""

    def handler(number, frame):
        raise Interrupted(number)

    with _handlers(handler):
        yield


class DeferredSignals:
    """Records SIGINT/SIGTERM for the loop to act on at its next safe point; a second signal raises at once."""

    def __init__(self) -> None:
        self.received: int | None = None

    def _handler(self, number, frame) -> None:
        if self.received is not None:
            raise Interrupted(number)
        self.received = number

    @contextlib.contextmanager
    def installed(self) -> Iterator["DeferredSignals"]:
        """Catch the signals for the block."""
        with _handlers(self._handler):
            yield self

    def raise_if_received(self) -> None:
        """Raise :class:`Interrupted` for a recorded signal."""
        if self.received is not None:
            raise Interrupted(self.received)
