"""Ctrl-C and SIGTERM for a node process that must finish cleanly: one stop, then none.

Both nodes use it with ``rclpy.init(signal_handler_options=SignalHandlerOptions.NO)``. Why not
rclpy's own handlers (``rclpy.init``'s default): on SIGINT they shut every context down from a
thread of their own, at once, while the main thread is still mid-step. Whatever a node does on its
way out then races that thread: the agent logs its tables, publishes its last status and closes
its bag, and a log line that loses the race makes rcl print "Failed to publish log message to
rosout: publisher's context is invalid"; the simulator, if the signal lands while it builds its
publishers, exits 1 with "rcl node's context is invalid". With these handlers the context stays
valid until ``main`` shuts it down itself, after the clean-up.

Two ways to stop:
- ``interrupt=True`` (the agent): the first signal raises ``KeyboardInterrupt`` in the main thread,
  which interrupts the step in progress in the agent's own loop.
- ``interrupt=False`` (the simulator): the first signal only sets ``requested``, and the main loop
  ends at its next check. Why: the simulator's main thread runs rclpy's executor, and an exception
  raised at an arbitrary bytecode in there can leave it half-updated (measured over 63 realtime
  stops: a Task built without its fields, "Exception ignored in Future.__del__"; and one process
  that stopped ticking and never exited). A Python handler runs only between bytecodes, so the loop must not
  block in rcl for long: the simulator waits at most 50 ms at a time, the agent 0.1 s.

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
    main thread (or, with ``interrupt=False``, only sets ``requested``); signals after it, or after
    ``disarm()``, are only counted in ``received``."""

    def __init__(self, signals: tuple[signal.Signals, ...] = STOP_SIGNALS, name: str = "",
                 interrupt: bool = True) -> None:
        self.signals = signals
        self.name = name  # prefixes the line a repeated signal writes to stderr
        self.interrupt = interrupt
        self.armed = True
        self.received: list[signal.Signals] = []
        self._previous: dict[signal.Signals, object] = {}

    def disarm(self) -> None:
        """From here on signals are ignored (the caller is cleaning up and will exit by itself)."""
        self.armed = False

    @property
    def requested(self) -> bool:
        """Whether a stop signal has come."""
        return bool(self.received)

    def _handle(self, signum: int, _frame: FrameType | None) -> None:
        received = signal.Signals(signum)
        self.received.append(received)
        if self.armed:
            self.armed = False
            if self.interrupt:
                raise KeyboardInterrupt(received.name)
            return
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
