"""The nodes' stop signals: one KeyboardInterrupt in the main thread (or one stop request), later signals ignored."""

from __future__ import annotations

import signal

import pytest

from sar_msgs_py.interrupts import InterruptOnce


@pytest.mark.parametrize("number", [signal.SIGINT, signal.SIGTERM])
def test_the_first_signal_interrupts_and_later_ones_are_only_counted(number: signal.Signals,
                                                                     capfd: pytest.CaptureFixture[str]) -> None:
    with InterruptOnce(name="probe") as interrupts:
        with pytest.raises(KeyboardInterrupt, match=number.name):
            signal.raise_signal(number)  # runs the Python handler before it returns
        signal.raise_signal(signal.SIGINT)  # e.g. a second Ctrl-C during the clean-up
        signal.raise_signal(signal.SIGTERM)
    assert interrupts.received == [number, signal.SIGINT, signal.SIGTERM]
    assert not interrupts.armed
    err = capfd.readouterr().err
    assert "[probe] SIGINT ignored: already stopping" in err and "[probe] SIGTERM ignored" in err


def test_after_disarm_no_signal_interrupts() -> None:
    with InterruptOnce() as interrupts:
        interrupts.disarm()
        signal.raise_signal(signal.SIGTERM)
    assert interrupts.received == [signal.SIGTERM]


def test_the_previous_handlers_come_back_even_where_sigint_was_ignored() -> None:
    """A shell starts background jobs with SIGINT ignored; the agent must still stop on it."""
    def term_handler(signum: int, frame: object) -> None:
        raise AssertionError("not reached")

    previous_int = signal.signal(signal.SIGINT, signal.SIG_IGN)
    previous_term = signal.signal(signal.SIGTERM, term_handler)
    try:
        with InterruptOnce():
            with pytest.raises(KeyboardInterrupt):
                signal.raise_signal(signal.SIGINT)
        assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
        assert signal.getsignal(signal.SIGTERM) is term_handler
    finally:
        signal.signal(signal.SIGINT, previous_int)
        signal.signal(signal.SIGTERM, previous_term)


def test_without_interrupt_the_first_signal_only_requests_a_stop(capfd: pytest.CaptureFixture[str]) -> None:
    """The simulator's mode: nothing is raised inside rclpy's executor; its loop polls ``requested``."""
    with InterruptOnce(name="probe", interrupt=False) as interrupts:
        assert not interrupts.requested
        signal.raise_signal(signal.SIGTERM)  # no KeyboardInterrupt
        assert interrupts.requested and not interrupts.armed
        signal.raise_signal(signal.SIGINT)
    assert interrupts.received == [signal.SIGTERM, signal.SIGINT]
    err = capfd.readouterr().err
    assert "[probe] SIGINT ignored: already stopping" in err and "SIGTERM ignored" not in err
