"""Atomic checkpoint writes and weights_only-safe loading."""

from __future__ import annotations

import _thread
import io
import os
import pickle
import signal
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch

from sar_agent import atomic, checkpoint
from sar_agent.checkpoint import (
    checkpoint_path,
    generator_state,
    latest_checkpoint,
    load_checkpoint,
    remove_interrupted_saves,
    replay_journal_dir,
    save_checkpoint,
    set_generator_state,
)

torch.set_num_threads(1)


def good_payload() -> dict[str, Any]:
    return {"weights": torch.arange(6, dtype=torch.float32), "episode": 3, "nested": {"shape": (1, 2), "none": None}}


def test_round_trip_keeps_tensors_and_plain_values(tmp_path: Path) -> None:
    path = tmp_path / "checkpoint.pt"
    save_checkpoint(path, good_payload())
    loaded = load_checkpoint(path)
    assert torch.equal(loaded["weights"], torch.arange(6, dtype=torch.float32))
    assert loaded["episode"] == 3 and loaded["nested"] == {"shape": (1, 2), "none": None}
    assert [p.name for p in tmp_path.iterdir()] == ["checkpoint.pt"]  # no temp file left


def test_generator_state_survives_weights_only_and_replays_draws(tmp_path: Path) -> None:
    generator = np.random.default_rng(np.random.SeedSequence(42))
    generator.random(3)
    state = generator_state(generator)
    assert state["state"]["state"] > 2**64  # 128-bit PCG64 ints: really big Python ints
    save_checkpoint(tmp_path / "rng.pt", {"rng": state})
    expected = generator.random(5)
    fresh = np.random.default_rng(0)
    set_generator_state(fresh, load_checkpoint(tmp_path / "rng.pt")["rng"])
    np.testing.assert_array_equal(fresh.random(5), expected)


def test_set_generator_state_refuses_other_bit_generator() -> None:
    state = generator_state(np.random.default_rng(0))
    with pytest.raises(ValueError, match="PCG64"):
        set_generator_state(np.random.Generator(np.random.MT19937(0)), state)


def test_failed_replace_keeps_old_checkpoint(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    path = tmp_path / "checkpoint.pt"
    save_checkpoint(path, good_payload())

    def crash(*_args: Any) -> None:
        raise OSError("simulated crash before rename")

    monkeypatch.setattr(atomic.os, "replace", crash)
    with pytest.raises(OSError, match="simulated"):
        save_checkpoint(path, {"episode": 4})
    assert load_checkpoint(path)["episode"] == 3
    assert [p.name for p in tmp_path.iterdir()] == ["checkpoint.pt"]


def test_crash_mid_write_never_touches_old_checkpoint(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    path = tmp_path / "checkpoint.pt"
    save_checkpoint(path, good_payload())
    real_save = torch.save

    def partial_save(obj: Any, f: str) -> None:
        buffer = io.BytesIO()
        real_save(obj, buffer)
        Path(f).write_bytes(buffer.getvalue()[:50])  # half a file, then the process "dies"
        raise KeyboardInterrupt

    monkeypatch.setattr(checkpoint.torch, "save", partial_save)
    with pytest.raises(KeyboardInterrupt):
        save_checkpoint(path, {"episode": 4})
    assert load_checkpoint(path)["episode"] == 3
    assert [p.name for p in tmp_path.iterdir()] == ["checkpoint.pt"]


def test_ctrl_c_during_a_write_is_a_keyboard_interrupt_and_leaves_a_checkpoint(
    tmp_path: Path, request: pytest.FixtureRequest
) -> None:
    # Through a Python file object, torch.save's C++ writer turned a Ctrl-C landing in its write
    # callback into RuntimeError("unexpected pos ..."), so an interrupted agent reported a failure.
    # interrupt_main() does nothing while SIGINT is ignored, which is how a shell hands it to a
    # command started in the background (a CI runner may do that): put Python's own Ctrl-C back.
    previous_handler = signal.signal(signal.SIGINT, signal.default_int_handler)
    request.addfinalizer(lambda: signal.signal(signal.SIGINT, previous_handler))
    path = tmp_path / "checkpoint.pt"
    payload = {"weights": [torch.randn(256, 256) for _ in range(8)]}
    save_checkpoint(path, payload)
    interrupted = 0
    for trial in range(30):
        fired = threading.Event()

        def interrupt(delay: float = 0.0003 * trial, fired: threading.Event = fired) -> None:
            time.sleep(delay)
            _thread.interrupt_main()
            fired.set()

        try:
            threading.Thread(target=interrupt).start()
            save_checkpoint(path, payload)
            fired.wait()
            time.sleep(0.01)  # let a late interrupt land here, outside the save
        except KeyboardInterrupt:
            interrupted += 1
        fired.wait()
        try:
            time.sleep(0.01)
        except KeyboardInterrupt:
            pass
        assert len(load_checkpoint(path)["weights"]) == 8
    assert interrupted == 30


@pytest.mark.parametrize("interrupted_close", [1, 2, 3])
def test_ctrl_c_just_after_a_close_never_closes_twice_nor_leaves_a_temp_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, interrupted_close: int
) -> None:
    # Python delivers a pending Ctrl-C when a C call returns, so a close can succeed and still raise.
    # A save closes three descriptors: mkstemp's, the temp file's fsync, the folder's fsync.
    path = tmp_path / "checkpoint.pt"
    save_checkpoint(path, {"generation": torch.tensor(1)})
    real_close, closes = os.close, []

    def close_then_interrupt(fd: int) -> None:
        real_close(fd)
        closes.append(fd)
        if len(closes) == interrupted_close:
            raise KeyboardInterrupt

    monkeypatch.setattr(atomic.os, "close", close_then_interrupt)
    with pytest.raises(KeyboardInterrupt):  # not OSError(EBADF) from closing the same number again
        save_checkpoint(path, {"generation": torch.tensor(2)})
    monkeypatch.undo()
    assert len(closes) == interrupted_close
    assert int(load_checkpoint(path)["generation"]) in (1, 2)
    assert [p.name for p in tmp_path.iterdir()] == ["checkpoint.pt"]


def test_replace_happens_only_after_fsync(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    events: list[str] = []
    real_fsync, real_replace = os.fsync, os.replace
    monkeypatch.setattr(atomic.os, "fsync", lambda fd: (events.append("fsync"), real_fsync(fd))[1])
    monkeypatch.setattr(atomic.os, "replace", lambda a, b: (events.append("replace"), real_replace(a, b))[1])
    save_checkpoint(tmp_path / "checkpoint.pt", good_payload())
    assert events == ["fsync", "replace", "fsync"]  # file data, rename, directory entry


ATTACK_MARKER = "attack_ran"


def run_attack(marker_path: str) -> None:
    Path(marker_path).write_text("pwned")


class Malicious:
    def __init__(self, marker_path: Path) -> None:
        self.marker_path = str(marker_path)

    def __reduce__(self) -> tuple[Any, tuple[str]]:
        return run_attack, (self.marker_path,)


def test_malicious_pickle_is_refused(tmp_path: Path) -> None:
    marker = tmp_path / ATTACK_MARKER
    path = tmp_path / "checkpoint.pt"
    torch.save({"episode": 1, "evil": Malicious(marker)}, path)
    with pytest.raises(pickle.UnpicklingError):
        load_checkpoint(path)
    assert not marker.exists()


def test_numpy_arrays_are_not_weights_only_safe(tmp_path: Path) -> None:
    """Why the learner converts every numpy array to a tensor before saving."""
    save_checkpoint(tmp_path / "checkpoint.pt", {"array": np.zeros(3)})
    with pytest.raises(pickle.UnpicklingError):
        load_checkpoint(tmp_path / "checkpoint.pt")


def test_layout_and_latest_checkpoint(tmp_path: Path) -> None:
    assert latest_checkpoint(tmp_path) is None
    assert replay_journal_dir(tmp_path) == tmp_path / "replay"
    save_checkpoint(checkpoint_path(tmp_path), good_payload())
    assert latest_checkpoint(tmp_path) == tmp_path / "checkpoint.pt"


def test_interrupted_saves_are_removed_and_nothing_else(tmp_path: Path) -> None:
    path = checkpoint_path(tmp_path)
    save_checkpoint(path, {"a": torch.zeros(2)})
    leftovers = [tmp_path / f".checkpoint.pt.{tag}.tmp" for tag in ("abc123", "xyz789")]
    for leftover in leftovers:
        leftover.write_bytes(b"half a checkpoint")
    other = tmp_path / ".segment.q1.tmp"  # the replay journal's own; not ours to remove
    other.write_bytes(b"x")
    assert remove_interrupted_saves(path) == sorted(leftovers)
    assert not any(p.exists() for p in leftovers)
    assert other.exists() and path.is_file()
    assert load_checkpoint(path)["a"].shape == (2,)
    assert remove_interrupted_saves(tmp_path / "missing" / "checkpoint.pt") == []
