"""ReplayBuffer ring semantics, state round trip and the incremental ReplayJournal."""

from __future__ import annotations

import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch

from sar_agent.checkpoint import load_checkpoint, save_checkpoint
from sar_agent.replay import ReplayBuffer, ReplayJournal

torch.set_num_threads(1)

OBS_SHAPE = (4, 5, 3)
ARRAY_NAMES = ("observations", "next_observations", "actions", "rewards", "discounts")


def transition(index: int) -> tuple[np.ndarray, int, float, np.ndarray, float]:
    """A transition whose every field encodes its global index, so slots are checkable."""
    obs = np.full(OBS_SHAPE, index % 256, dtype=np.uint8)
    next_obs = np.full(OBS_SHAPE, (index + 1) % 256, dtype=np.uint8)
    return obs, index % 5, float(index), next_obs, 0.0 if index % 7 == 0 else 0.99


def fill(buffer: ReplayBuffer, start: int, count: int) -> int:
    for index in range(start, start + count):
        buffer.add(*transition(index))
    return start + count


def assert_same_storage(a: ReplayBuffer, b: ReplayBuffer) -> None:
    for name in ARRAY_NAMES:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert (a.pos, a.full, a.total_added, len(a)) == (b.pos, b.full, b.total_added, len(b))


def assert_same_samples(a: ReplayBuffer, b: ReplayBuffer, draws: int = 5) -> None:
    for _ in range(draws):
        for x, y in zip(a.sample(8), b.sample(8)):
            assert (x is None and y is None) or torch.equal(x, y)


def test_ring_wraps_and_overwrites_oldest() -> None:
    buffer = ReplayBuffer(5, OBS_SHAPE, seed=0)
    fill(buffer, 0, 7)
    assert (buffer.pos, buffer.full, len(buffer), buffer.total_added) == (2, True, 5, 7)
    # Slots 0 and 1 now hold transitions 5 and 6, slots 2..4 still 2..4.
    assert buffer.rewards.tolist() == [5.0, 6.0, 2.0, 3.0, 4.0]
    assert buffer.observations[1, 0, 0, 0] == 6 and buffer.next_observations[1, 0, 0, 0] == 7
    assert buffer.discounts[0] == pytest.approx(0.99) and buffer.discounts[2] == pytest.approx(0.99)


def test_sample_only_from_filled_part_and_dtypes() -> None:
    buffer = ReplayBuffer(100, OBS_SHAPE, seed=1)
    fill(buffer, 1, 3)  # rewards 1, 2, 3 in slots 0..2; slots 3.. are zeros
    batch = buffer.sample(500)
    assert set(batch.rewards.tolist()) == {1.0, 2.0, 3.0}
    assert batch.observations.dtype == torch.uint8 and batch.observations.shape == (500, *OBS_SHAPE)
    assert batch.actions.dtype == torch.int64 and batch.discounts.dtype == torch.float32
    # Each sampled row is one consistent transition.
    assert torch.equal(batch.observations[:, 0, 0, 0].float(), batch.rewards)


def test_sample_empty_buffer_raises() -> None:
    with pytest.raises(ValueError, match="empty"):
        ReplayBuffer(4, OBS_SHAPE, seed=0).sample(2)


def test_state_dict_round_trip_through_checkpoint(tmp_path: Path) -> None:
    original = ReplayBuffer(6, OBS_SHAPE, seed=3)
    fill(original, 0, 9)
    original.sample(4)  # advance the sampling RNG so its state matters
    save_checkpoint(tmp_path / "replay.pt", original.state_dict())
    restored = ReplayBuffer(6, OBS_SHAPE, seed=99)
    restored.load_state_dict(load_checkpoint(tmp_path / "replay.pt"))
    assert_same_storage(original, restored)
    assert_same_samples(original, restored)


def test_state_dict_is_a_snapshot() -> None:
    buffer = ReplayBuffer(4, OBS_SHAPE, seed=0)
    fill(buffer, 0, 2)
    state = buffer.state_dict()
    fill(buffer, 2, 3)
    assert state["storage"]["rewards"].tolist() == [0.0, 1.0, 0.0, 0.0]


def test_load_state_dict_refuses_other_geometry() -> None:
    state = ReplayBuffer(4, OBS_SHAPE, seed=0).state_dict()
    with pytest.raises(ValueError, match="capacity"):
        ReplayBuffer(5, OBS_SHAPE, seed=0).load_state_dict(state)


def test_small_state_refused_while_transitions_are_unjournaled(tmp_path: Path) -> None:
    buffer = ReplayBuffer(4, OBS_SHAPE, seed=0)
    fill(buffer, 0, 2)
    with pytest.raises(RuntimeError, match="flush"):
        buffer.state_dict(include_storage=False)
    ReplayJournal(tmp_path).flush(buffer, segment_id=0)
    assert "storage" not in buffer.state_dict(include_storage=False)


# Episode lengths chosen so the 16-slot ring wraps several times, including one episode
# longer than the whole ring.
EPISODE_LENGTHS = (5, 7, 3, 9, 6, 20, 4, 8, 2)
CAPACITY = 16


def run_episodes_with_flushes(buffer: ReplayBuffer, journal: ReplayJournal) -> list[dict]:
    """Fill the buffer episode by episode; return the small state after each flush."""
    states, next_index = [], 0
    for episode, length in enumerate(EPISODE_LENGTHS):
        next_index = fill(buffer, next_index, length)
        buffer.sample(3)  # the sampling RNG advances between checkpoints in real training
        journal.flush(buffer, segment_id=episode)
        states.append(buffer.state_dict(include_storage=False))
    return states


def test_journal_restore_is_byte_identical_and_samples_match(tmp_path: Path) -> None:
    original = ReplayBuffer(CAPACITY, OBS_SHAPE, seed=5)
    journal = ReplayJournal(tmp_path / "replay")
    state = run_episodes_with_flushes(original, journal)[-1]
    restored = ReplayBuffer(CAPACITY, OBS_SHAPE, seed=123)
    ReplayJournal(tmp_path / "replay").restore(restored, state)
    assert original.total_added == sum(EPISODE_LENGTHS) and original.full
    assert_same_storage(original, restored)
    assert_same_samples(original, restored)
    # Dead segments were pruned: only the last few episodes can still be in 16 slots.
    assert len(list((tmp_path / "replay").glob("segment_*.npz"))) <= 4


def test_journal_restore_from_every_checkpoint_survives_one_more_flush(tmp_path: Path) -> None:
    """A crash between flush k+1 and checkpoint k+1: checkpoint k must still restore.

    This covers both an orphan segment k+1 on disk and segments retired by flush k+1.
    """
    snapshots = []
    buffer = ReplayBuffer(CAPACITY, OBS_SHAPE, seed=7)
    journal_dir = tmp_path / "replay"
    journal = ReplayJournal(journal_dir)
    next_index = 0
    for episode, length in enumerate(EPISODE_LENGTHS):
        next_index = fill(buffer, next_index, length)
        journal.flush(buffer, segment_id=episode)
        if snapshots:  # disk now holds flush `episode`; checkpoint `episode - 1` is the durable one
            state, arrays = snapshots[-1]
            crash_dir = tmp_path / f"crash_{episode}"
            shutil.copytree(journal_dir, crash_dir)
            restored = ReplayBuffer(CAPACITY, OBS_SHAPE, seed=0)
            ReplayJournal(crash_dir).restore(restored, state)
            for name in ARRAY_NAMES:
                np.testing.assert_array_equal(getattr(restored, name), arrays[name], err_msg=name)
            assert restored.total_added == state["total_added"]
            assert not (crash_dir / f"segment_{episode:06d}.npz").exists()  # orphan removed
        arrays = {n: getattr(buffer, n).copy() for n in ARRAY_NAMES}
        snapshots.append((buffer.state_dict(include_storage=False), arrays))


def test_restored_buffer_keeps_journaling(tmp_path: Path) -> None:
    original = ReplayBuffer(CAPACITY, OBS_SHAPE, seed=2)
    journal_dir = tmp_path / "replay"
    state = run_episodes_with_flushes(original, ReplayJournal(journal_dir))[-1]
    resumed = ReplayBuffer(CAPACITY, OBS_SHAPE, seed=0)
    resumed_journal = ReplayJournal(journal_dir)
    resumed_journal.restore(resumed, state)
    for buffer, journal in ((original, None), (resumed, resumed_journal)):
        fill(buffer, sum(EPISODE_LENGTHS), 11)
        if journal is not None:
            journal.flush(buffer, segment_id=len(EPISODE_LENGTHS))
    again = ReplayBuffer(CAPACITY, OBS_SHAPE, seed=0)
    ReplayJournal(journal_dir).restore(again, resumed.state_dict(include_storage=False))
    assert_same_storage(original, again)
    assert_same_samples(original, again)


def test_restore_reports_missing_segment(tmp_path: Path) -> None:
    buffer = ReplayBuffer(CAPACITY, OBS_SHAPE, seed=0)
    state = run_episodes_with_flushes(buffer, ReplayJournal(tmp_path))[-1]
    for path in tmp_path.glob("segment_*.npz"):
        path.unlink()
    with pytest.raises(FileNotFoundError, match="segment"):
        ReplayJournal(tmp_path).restore(ReplayBuffer(CAPACITY, OBS_SHAPE, seed=0), state)


def test_flush_refuses_non_increasing_segment_id(tmp_path: Path) -> None:
    buffer = ReplayBuffer(CAPACITY, OBS_SHAPE, seed=0)
    journal = ReplayJournal(tmp_path)
    fill(buffer, 0, 3)
    journal.flush(buffer, segment_id=4)
    fill(buffer, 3, 3)
    with pytest.raises(ValueError, match="increase"):
        journal.flush(buffer, segment_id=4)


# --- auxiliary targets ------------------------------------------------------------------------
AUX_SIZE = 4


def add_journaled_episodes(buffer: ReplayBuffer, journal: ReplayJournal,
                           extra: Callable[[int, int], dict[str, Any]]) -> None:
    """Episodes of EPISODE_LENGTHS, transition(index) plus ``extra(index, step in episode)`` each, every
    episode journaled at its end as the trainer does."""
    index = 0
    for episode, length in enumerate(EPISODE_LENGTHS):
        for step in range(length):
            buffer.add(*transition(index), **extra(index, step))
            index += 1
        journal.flush(buffer, segment_id=episode)


def aux_of(index: int) -> np.ndarray:
    return np.array([index, -index, index / 2, index % 2], dtype=np.float32)


def test_aux_targets_are_stored_sampled_and_journaled_with_their_transitions(tmp_path: Path) -> None:
    buffer = ReplayBuffer(CAPACITY, OBS_SHAPE, seed=4, aux_size=AUX_SIZE)
    # Every third transition has no ground truth: it is stored as NaN.
    add_journaled_episodes(buffer, ReplayJournal(tmp_path / "replay"),
                           lambda index, _step: {"aux_target": None if index % 3 == 0 else aux_of(index)})
    batch = buffer.sample(64)
    assert batch.aux_targets is not None and batch.aux_targets.shape == (64, AUX_SIZE)
    for reward, aux in zip(batch.rewards.tolist(), batch.aux_targets.numpy()):
        if int(reward) % 3 == 0:
            assert np.isnan(aux).all()
        else:
            np.testing.assert_array_equal(aux, aux_of(int(reward)))
    state = buffer.state_dict(include_storage=False)
    assert state["aux_size"] == AUX_SIZE
    restored = ReplayBuffer(CAPACITY, OBS_SHAPE, seed=0, aux_size=AUX_SIZE)
    ReplayJournal(tmp_path / "replay").restore(restored, state)
    np.testing.assert_array_equal(restored.aux_targets, buffer.aux_targets)
    assert_same_storage(buffer, restored)
    with pytest.raises(ValueError, match="aux_size=4 sequences=False labels=False, buffer has .* aux_size=0"):
        ReplayBuffer(CAPACITY, OBS_SHAPE, seed=0).load_state_dict(buffer.state_dict())


def test_a_buffer_without_aux_targets_stores_and_writes_nothing_of_them(tmp_path: Path) -> None:
    buffer = ReplayBuffer(CAPACITY, OBS_SHAPE, seed=0)
    fill(buffer, 0, 5)
    assert buffer.sample(4).aux_targets is None
    state = buffer.state_dict()
    assert "aux_size" not in state and "aux_targets" not in state["storage"]
    ReplayJournal(tmp_path).flush(buffer, segment_id=0)
    with np.load(tmp_path / "segment_000000.npz") as segment:
        assert "aux_targets" not in segment.files


def test_sequences_follow_each_episode_back_to_its_start_or_to_the_oldest_live_step(tmp_path: Path) -> None:
    buffer = ReplayBuffer(CAPACITY, OBS_SHAPE, seed=3, sequences=True)
    add_journaled_episodes(buffer, ReplayJournal(tmp_path / "replay"),
                           lambda index, step: {"previous": index - 1 if step else -1})
    starts = np.cumsum((0, *EPISODE_LENGTHS))  # global index of each episode's first step
    oldest = buffer.live_start_total()
    batch = buffer.sample_sequences(200, 6)
    for rewards, valid in zip(batch.rewards.long(), batch.valid):
        steps = rewards[valid]  # the rewards are the global indices
        assert valid[-1] and torch.equal(valid, torch.sort(valid).values)  # padding only in front
        assert torch.equal(steps - steps[0], torch.arange(len(steps)))
        episode_start = starts[np.searchsorted(starts, int(steps[-1]), side="right") - 1]
        assert int(steps[0]) >= max(episode_start, oldest)  # never into the episode before, nor out of the ring
        assert len(steps) == 6 or int(steps[0]) in (episode_start, oldest)
    state = buffer.state_dict(include_storage=False)
    assert state["sequences"] is True
    restored = ReplayBuffer(CAPACITY, OBS_SHAPE, seed=0, sequences=True)
    ReplayJournal(tmp_path / "replay").restore(restored, state)
    np.testing.assert_array_equal(restored.previous, buffer.previous)
    with pytest.raises(ValueError, match="sequences=True labels=False, buffer has .* sequences=False"):
        ReplayBuffer(CAPACITY, OBS_SHAPE, seed=0).load_state_dict(buffer.state_dict())
    with pytest.raises(RuntimeError, match="no sequences"):
        ReplayBuffer(CAPACITY, OBS_SHAPE, seed=0).sample_sequences(2, 3)


# --- demonstrations ---------------------------------------------------------------------------
def test_demonstrations_keep_their_slots_while_the_ring_wraps_over_the_rest() -> None:
    buffer = ReplayBuffer(6, OBS_SHAPE, seed=0)
    for index in range(2):
        buffer.add(*transition(index), demonstration=True)
    fill(buffer, 2, 9)  # transitions 2..10 round the 4 slots after the demonstrations
    assert (buffer.demonstrations, buffer.pos, buffer.full, len(buffer), buffer.total_added) == (2, 3, True, 6, 11)
    assert buffer.rewards.tolist() == [0.0, 1.0, 10.0, 7.0, 8.0, 9.0]
    assert buffer.live_start_total() == 7
    batch = buffer.sample(200)
    assert batch.demonstration is not None and batch.demonstration.dtype == torch.bool
    assert torch.equal(batch.demonstration, batch.rewards < 2)  # exactly the demonstrations' samples
    assert batch.demonstration.any() and not batch.demonstration.all()
    with pytest.raises(ValueError, match="before any other transition"):
        buffer.add(*transition(11), demonstration=True)
    small = ReplayBuffer(3, OBS_SHAPE, seed=0)
    for index in range(2):
        small.add(*transition(index), demonstration=True)
    with pytest.raises(ValueError, match="would fill the replay buffer"):  # one slot at least for the others
        small.add(*transition(2), demonstration=True)
    with pytest.raises(ValueError, match="sequences keeps no demonstrations"):
        ReplayBuffer(6, OBS_SHAPE, seed=0, sequences=True).add(*transition(0), demonstration=True)


def test_demonstrations_survive_journal_restore_and_checkpoint(tmp_path: Path) -> None:
    buffer = ReplayBuffer(CAPACITY, OBS_SHAPE, seed=6)
    journal = ReplayJournal(tmp_path / "replay")
    # Episode 0 is a demonstration (5 transitions); the others wrap the remaining 11 slots many times.
    add_journaled_episodes(buffer, journal, lambda index, _step: {"demonstration": index < EPISODE_LENGTHS[0]})
    assert buffer.total_added == sum(EPISODE_LENGTHS) > 3 * CAPACITY
    assert buffer.rewards[:5].tolist() == [0.0, 1.0, 2.0, 3.0, 4.0]
    assert (tmp_path / "replay" / "segment_000000.npz").is_file()  # never retired: its transitions stay
    state = buffer.state_dict(include_storage=False)
    assert state["demonstrations"] == 5 and "demonstrations" not in ReplayBuffer(4, OBS_SHAPE, seed=0).state_dict()
    save_checkpoint(tmp_path / "replay.pt", state)
    restored = ReplayBuffer(CAPACITY, OBS_SHAPE, seed=0)
    ReplayJournal(tmp_path / "replay").restore(restored, load_checkpoint(tmp_path / "replay.pt"))
    assert restored.demonstrations == 5
    assert_same_storage(buffer, restored)
    assert_same_samples(buffer, restored)
    with_storage = ReplayBuffer(CAPACITY, OBS_SHAPE, seed=0)
    with_storage.load_state_dict(buffer.state_dict())
    assert with_storage.demonstrations == 5
    assert_same_storage(buffer, with_storage)
    # Journaling goes on after a restore, and the ring keeps going round the same slots.
    fill(buffer, buffer.total_added, 7)
    fill(restored, restored.total_added, 7)
    assert_same_storage(buffer, restored)


# --- teacher labels ---------------------------------------------------------------------------
def test_labels_are_stored_sampled_and_journaled_with_their_transitions(tmp_path: Path) -> None:
    buffer = ReplayBuffer(CAPACITY, OBS_SHAPE, seed=4, labels=True)
    # Every fourth transition has no label (-1).
    add_journaled_episodes(buffer, ReplayJournal(tmp_path / "replay"),
                           lambda index, _step: {"teacher_action": -1 if index % 4 == 0 else index % 5})
    batch = buffer.sample(64)
    assert batch.teacher_actions is not None and batch.teacher_actions.dtype == torch.int64
    expected = [-1 if int(reward) % 4 == 0 else int(reward) % 5 for reward in batch.rewards.tolist()]
    assert batch.teacher_actions.tolist() == expected
    state = buffer.state_dict(include_storage=False)
    assert state["labels"] is True
    restored = ReplayBuffer(CAPACITY, OBS_SHAPE, seed=0, labels=True)
    ReplayJournal(tmp_path / "replay").restore(restored, state)
    np.testing.assert_array_equal(restored.teacher_actions, buffer.teacher_actions)
    assert_same_storage(buffer, restored)
    with pytest.raises(ValueError, match="labels=True, buffer has .* labels=False"):
        ReplayBuffer(CAPACITY, OBS_SHAPE, seed=0).load_state_dict(buffer.state_dict())


def test_a_buffer_without_labels_keeps_none() -> None:
    buffer = ReplayBuffer(CAPACITY, OBS_SHAPE, seed=0)
    fill(buffer, 0, 5)
    assert buffer.sample(4).teacher_actions is None
    assert "labels" not in buffer.state_dict() and "teacher_actions" not in buffer.state_dict()["storage"]
