"""Ctrl-C and SIGTERM for a process that must finish cleanly: one ``KeyboardInterrupt``, then none.

Why not rclpy's own handlers (``rclpy.init``'s default): on SIGINT they shut every context down
from a thread of their own, at once, while the main thread is still mid-step. Whatever the agent
does on its way out (log the tables, publish the last status, close the bag) then races that
thread, and a log line that loses the race makes rcl print "Failed to publish log message to
rosout: publisher's context is invalid". With these handlers the signal only interrupts the main
thread; the context stays valid until ``main`` shuts it down itself, after the clean-up.

A later signal while the process cleans up is counted and ignored, so a second Ctrl-C cannot cut
a checkpoint save or the bag's close short (SIGKILL still stops it at once, and leaves the last
checkpoint readable: checkpoints are written atomically).
"""

from __future__ import annotations

import os
import signal
from types import FrameType, TracebackType

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class InterruptOnce:
    """While entered (in the main thread), the first stop signal raises ``KeyboardInterrupt`` in the
    main thread; signals after it, or after ``disarm()``, are only counted in ``received``."""

    def __init__(self, signals: tuple[signal.Signals, ...] = STOP_SIGNALS, name: str = "") -> None:
        self.signals = signals
        self.name = name  # prefixes the line a repeated signal writes to stderr
        self.armed = True
        self.received: list[signal.Signals] = []
        self._previous: dict[signal.Signals, object] = {}

    def disarm(self) -> None:
        """From here on signals are ignored (the caller is cleaning up and will exit by itself)."""
        self.armed = False

    def _handle(self, signum: int, _frame: FrameType | None) -> None:
        received = signal.Signals(signum)
        self.received.append(received)
        if self.armed:
            self.armed = False
            raise KeyboardInterrupt(received.name)
        # os.write, not print: a print from a handler that interrupted another print raises
        # "reentrant call" on the buffered stream.
        prefix = f"[{self.name}] " if self.name else ""
        os.write(2, f"{prefix}{received.name} ignored: already stopping (SIGKILL forces it)\n".encode())

    def __enter__(self) -> InterruptOnce:
        self._previous = {s: signal.signal(s, self._handle) for s in self.signals}
        return self

    def __exit__(self, kind: type[BaseException] | None, error: BaseException | None,
                 traceback: TracebackType | None) -> None:
        for number, handler in self._previous.items():
            # None: the handler was set outside Python; the closest to it that can be restored
            signal.signal(number, signal.SIG_DFL if handler is None else handler)
