"""Preallocated uint8 ring replay buffer and its incremental on-disk journal.

Each stored transition is (obs, action, reward, next_obs, discount) where ``reward`` is
the (possibly n-step, already scaled) return and ``discount`` is the factor applied to the
bootstrap value: gamma**k for a k-step transition that may bootstrap, 0.0 when the episode
terminated inside it. The TD target is therefore always ``reward + discount * Q(next_obs)``
and no separate ``terminated`` flag is stored.

With ``aux_size`` > 0 each transition also carries a float32 vector of auxiliary targets for its
observation (ground truth the network learns to predict beside its Q-values, e.g. where the victim
is); NaN where the ground truth was unknown. Without, nothing about it is stored or written.

With ``labels`` each transition also carries a teacher's action for its observation (DAgger's
label: what the planner would do there; -1 where there was none), stored and written the same way.

Transitions carry a global index ``g`` (0, 1, 2, ... over the whole run); transition ``g``
lives in ring slot ``g % capacity`` (``slots``). The journal relies on this to put restored
transitions back at exactly their original slots.

Demonstrations (DQfD: transitions of a controller, kept for good) come before any other
transition: the first ``demonstrations`` slots hold them and are never overwritten, and the ring
wraps over the slots after them (transition ``g >= demonstrations`` lives in slot
``demonstrations + (g - demonstrations) % (capacity - demonstrations)``). Whether a transition is
one is where it lives, so the flag costs no storage: the buffer's small state (the checkpoint's,
which the journal is restored with) carries their count.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import torch

from sar_agent.atomic import TEMP_SUFFIX, fsync_path, write_bytes_atomically
from sar_agent.checkpoint import generator_state, set_generator_state

_STORAGE_FIELDS = ("observations", "next_observations", "actions", "rewards", "discounts")
_SEGMENT_PATTERN = re.compile(r"^segment_(\d{6,})\.npz$")


class ReplayBatch(NamedTuple):
    """A sampled minibatch; observations stay uint8 (N,H,W,C) until the network."""

    observations: torch.Tensor
    actions: torch.Tensor
    rewards: torch.Tensor
    next_observations: torch.Tensor
    discounts: torch.Tensor
    aux_targets: torch.Tensor | None = None  # N, aux_size float32 (NaN: unknown); None without aux targets
    demonstration: torch.Tensor | None = None  # N bool: a demonstration's transition; None in a batch made by hand
    teacher_actions: torch.Tensor | None = None  # N int64, the planner's label (-1: none); None without labels


class SequenceBatch(NamedTuple):
    """Sampled stretches of episodes, N sequences of T consecutive steps (uint8 N,T,H,W,C images).

    ``valid`` (N,T) is False where a sequence ran past its episode's first step or out of the ring:
    those steps come before the valid ones, hold copies of the first valid step and are learned
    from by nobody; a recurrent net starts from a zero state at each sequence's first valid step.
    """

    observations: torch.Tensor
    actions: torch.Tensor
    rewards: torch.Tensor
    next_observations: torch.Tensor
    discounts: torch.Tensor
    valid: torch.Tensor
    teacher_actions: torch.Tensor | None = None  # N,T int64, the teacher's label (-1: none); None without labels


@dataclass(frozen=True)
class JournalSegment:
    """One journal file: the transitions with global indices [start_total, end_total)."""

    segment_id: int
    start_total: int
    end_total: int

    def to_list(self) -> list[int]:
        return [self.segment_id, self.start_total, self.end_total]

    @classmethod
    def from_list(cls, values: list[int]) -> JournalSegment:
        segment_id, start_total, end_total = (int(v) for v in values)
        return cls(segment_id, start_total, end_total)


class ReplayBuffer:
    """SB3-style ring buffer with separate obs/next_obs arrays (simple, memory is fine)."""

    def __init__(self, capacity: int, obs_shape: tuple[int, int, int], seed: int | np.random.SeedSequence,
                 aux_size: int = 0, sequences: bool = False, labels: bool = False) -> None:
        if capacity < 1:
            raise ValueError(f"replay capacity must be >= 1, got {capacity}")
        if aux_size < 0:
            raise ValueError(f"aux_size must be >= 0, got {aux_size}")
        self.aux_size = int(aux_size)
        self.sequences = bool(sequences)
        self.labels = bool(labels)
        self.storage_fields = (_STORAGE_FIELDS + (("aux_targets",) if self.aux_size else ())
                               + (("previous",) if self.sequences else ())
                               + (("teacher_actions",) if self.labels else ()))
        self.capacity = int(capacity)
        self.obs_shape = tuple(int(s) for s in obs_shape)
        self.observations = np.zeros((self.capacity, *self.obs_shape), dtype=np.uint8)
        self.next_observations = np.zeros((self.capacity, *self.obs_shape), dtype=np.uint8)
        self.actions = np.zeros(self.capacity, dtype=np.int64)
        self.rewards = np.zeros(self.capacity, dtype=np.float32)
        self.discounts = np.zeros(self.capacity, dtype=np.float32)
        self.aux_targets = np.full((self.capacity, self.aux_size), np.nan, dtype=np.float32)
        self.previous = np.full(self.capacity if self.sequences else 0, -1, dtype=np.int64)
        self.teacher_actions = np.full(self.capacity if self.labels else 0, -1, dtype=np.int64)
        self.pos = 0
        self.full = False
        self.total_added = 0
        self.demonstrations = 0  # the first slots, kept for good (see the module's docstring)
        # Journal bookkeeping: transitions with global index >= flushed_total are not on
        # disk yet; journal_segments are the files still needed to rebuild the ring;
        # retired_segments were dropped at the last flush and are deleted at the next one
        # (one flush late, so the checkpoint written before that flush still finds them).
        self.flushed_total = 0
        self.journal_segments: list[JournalSegment] = []
        self.retired_segments: list[JournalSegment] = []
        self.rng = np.random.default_rng(seed)

    def __len__(self) -> int:
        return self.capacity if self.full else self.pos

    def add(self, obs: np.ndarray, action: int, reward: float, next_obs: np.ndarray, discount: float,
            aux_target: np.ndarray | None = None, previous: int = -1, demonstration: bool = False,
            teacher_action: int = -1) -> None:
        """Store one transition; ``previous``: the global index of the transition before it in its
        episode (-1: its first step), kept only by a buffer with ``sequences``; ``demonstration``: keep
        it for good (only before any other transition); ``teacher_action``: a teacher's label for
        ``obs`` (-1: none), kept only by a buffer with ``labels``."""
        if demonstration:
            self._check_demonstration()
        if self.sequences:
            self.previous[self.pos] = previous
        if self.labels:
            self.teacher_actions[self.pos] = teacher_action
        if self.aux_size:
            self.aux_targets[self.pos] = np.nan if aux_target is None else aux_target
        self.observations[self.pos] = obs
        self.next_observations[self.pos] = next_obs
        self.actions[self.pos] = action
        self.rewards[self.pos] = reward
        self.discounts[self.pos] = discount
        self.demonstrations += int(demonstration)
        self.total_added += 1
        kept = self.demonstrations
        self.pos = kept + (self.total_added - kept) % (self.capacity - kept)
        self.full = self.total_added >= self.capacity

    def _check_demonstration(self) -> None:
        if self.sequences:
            raise ValueError("a replay buffer with sequences keeps no demonstrations")
        if self.total_added != self.demonstrations:
            raise ValueError("demonstrations come before any other transition; "
                             f"{self.total_added - self.demonstrations} others are stored already")
        if self.demonstrations >= self.capacity - 1:
            raise ValueError(f"demonstrations would fill the replay buffer ({self.capacity} slots, one at least for "
                             "the others): raise buffer_size or lower demo_episodes")

    def sample(self, batch_size: int) -> ReplayBatch:
        """Uniform sample with replacement from the filled part only."""
        if len(self) == 0:
            raise ValueError("cannot sample from an empty replay buffer")
        indices = self.rng.integers(0, len(self), size=batch_size)
        return ReplayBatch(**self._transitions_at(indices),
                           aux_targets=torch.from_numpy(self.aux_targets[indices]) if self.aux_size else None,
                           demonstration=torch.from_numpy(indices < self.demonstrations),
                           teacher_actions=torch.from_numpy(self.teacher_actions[indices]) if self.labels else None)

    def _transitions_at(self, slots: np.ndarray) -> dict[str, torch.Tensor]:
        """The five transition fields at ``slots`` (any shape of slot indices), as tensors."""
        return {name: torch.from_numpy(getattr(self, name)[slots]) for name in _STORAGE_FIELDS}

    def sample_sequences(self, batch_size: int, length: int) -> SequenceBatch:
        """``batch_size`` sequences of ``length`` consecutive steps of one episode, each ending at a
        transition drawn uniformly (with replacement) from the filled part, traced back through
        ``previous``; a sequence that reaches its episode's first step, or the oldest transition
        still in the ring, is padded in front (``valid`` False)."""
        if not self.sequences:
            raise RuntimeError("this replay buffer keeps no sequences (sequences=False)")
        if len(self) == 0:
            raise ValueError("cannot sample from an empty replay buffer")
        oldest = self.live_start_total()
        steps = np.empty((batch_size, length), dtype=np.int64)  # global indices
        valid = np.zeros((batch_size, length), dtype=bool)
        steps[:, -1] = oldest + self.rng.integers(0, len(self), size=batch_size)
        valid[:, -1] = True
        for k in range(length - 2, -1, -1):
            before = self.previous[steps[:, k + 1] % self.capacity]
            valid[:, k] = valid[:, k + 1] & (before >= oldest)
            steps[:, k] = np.where(valid[:, k], before, steps[:, k + 1])
        slots = steps % self.capacity
        return SequenceBatch(**self._transitions_at(slots), valid=torch.from_numpy(valid),
                             teacher_actions=torch.from_numpy(self.teacher_actions[slots]) if self.labels else None)

    def live_start_total(self) -> int:
        """Global index of the oldest transition still in the ring (the demonstrations before it stay)."""
        return max(self.demonstrations, self.total_added - (self.capacity - self.demonstrations))

    def slots(self, totals: np.ndarray) -> np.ndarray:
        """The slots of the transitions with global indices ``totals``."""
        kept = self.demonstrations
        return np.where(totals < kept, totals, kept + (totals - kept) % (self.capacity - kept))

    def live(self, totals: np.ndarray) -> np.ndarray:
        """Which of the global indices ``totals`` are still stored (demonstrations always are)."""
        return (totals < self.demonstrations) | (totals >= self.live_start_total())

    def unflushed_slots(self) -> tuple[int, int]:
        """Global index range [start, end) of live transitions not yet in the journal."""
        live_start = self.live_start_total()
        if self.flushed_total < self.demonstrations < live_start:
            raise RuntimeError("the ring wrapped before the demonstrations were journaled: flush after the last one")
        start = self.flushed_total if self.flushed_total < self.demonstrations else max(self.flushed_total, live_start)
        return start, self.total_added

    def state_dict(self, include_storage: bool = True) -> dict[str, Any]:
        """Weights_only-safe state. Without storage, it must be paired with a journal flush."""
        if not include_storage and self.flushed_total != self.total_added:
            raise RuntimeError(
                f"replay state without storage requested but {self.total_added - self.flushed_total} "
                "transitions are not journaled yet: call ReplayJournal.flush() first"
            )
        state: dict[str, Any] = {
            "capacity": self.capacity,
            "obs_shape": self.obs_shape,
            "pos": self.pos,
            "full": self.full,
            "total_added": self.total_added,
            "flushed_total": self.flushed_total,
            "journal_segments": [s.to_list() for s in self.journal_segments],
            "retired_segments": [s.to_list() for s in self.retired_segments],
            "rng": generator_state(self.rng),
        }
        if self.aux_size:  # only then, so states without auxiliary targets stay as they were
            state["aux_size"] = self.aux_size
        if self.sequences:  # likewise
            state["sequences"] = True
        if self.demonstrations:  # likewise
            state["demonstrations"] = self.demonstrations
        if self.labels:  # likewise
            state["labels"] = True
        if include_storage:
            # Copies: the state is a snapshot, the live arrays keep changing.
            state["storage"] = {name: torch.from_numpy(getattr(self, name).copy()) for name in self.storage_fields}
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore counters, RNG and (if present) storage; without storage, arrays are zeroed
        and the caller (ReplayJournal.restore) refills them."""
        aux_size = int(state.get("aux_size", 0))  # absent from states that predate auxiliary targets
        sequences = bool(state.get("sequences", False))  # and sequences
        labels = bool(state.get("labels", False))  # and labels
        if (int(state["capacity"]) != self.capacity or tuple(state["obs_shape"]) != self.obs_shape
                or aux_size != self.aux_size or sequences != self.sequences or labels != self.labels):
            raise ValueError(
                f"replay state is for capacity={state['capacity']} obs_shape={tuple(state['obs_shape'])} "
                f"aux_size={aux_size} sequences={sequences} labels={labels}, buffer has capacity={self.capacity} "
                f"obs_shape={self.obs_shape} aux_size={self.aux_size} sequences={self.sequences} labels={self.labels}"
            )
        self.pos = int(state["pos"])
        self.full = bool(state["full"])
        self.total_added = int(state["total_added"])
        self.demonstrations = int(state.get("demonstrations", 0))  # absent from states without any
        self.flushed_total = int(state["flushed_total"])
        self.journal_segments = [JournalSegment.from_list(s) for s in state["journal_segments"]]
        self.retired_segments = [JournalSegment.from_list(s) for s in state["retired_segments"]]
        set_generator_state(self.rng, state["rng"])
        storage = state.get("storage")
        for name in self.storage_fields:
            array = getattr(self, name)
            if storage is None:
                array.fill({"aux_targets": np.nan, "previous": -1, "teacher_actions": -1}.get(name, 0))
            else:
                array[...] = storage[name].numpy()


class ReplayJournal:
    """Incremental on-disk copy of a ReplayBuffer, one compressed segment per flush.

    Protocol (at every episode end)::

        journal.flush(buffer, segment_id=episode)          # new transitions -> disk
        save_checkpoint(path, {..., "replay": buffer.state_dict(include_storage=False)})

    and on resume ``journal.restore(buffer, checkpoint["replay"])``. A crash between the two
    steps leaves a segment the checkpoint doesn't know about; restore ignores and deletes
    it, and segments are deleted one flush late so the previous checkpoint stays usable.
    """

    def __init__(self, directory: Path) -> None:
        self.directory = Path(directory)
        self.directory.mkdir(parents=True, exist_ok=True)

    def segment_path(self, segment_id: int) -> Path:
        return self.directory / f"segment_{segment_id:06d}.npz"

    def flush(self, buffer: ReplayBuffer, segment_id: int) -> None:
        """Write transitions added since the previous flush; prune dead segments."""
        if buffer.journal_segments and segment_id <= buffer.journal_segments[-1].segment_id:
            raise ValueError(
                f"segment_id must increase: got {segment_id}, last is {buffer.journal_segments[-1].segment_id}"
            )
        start_total, end_total = buffer.unflushed_slots()
        if end_total > start_total:
            self._write_segment(buffer, segment_id, start_total, end_total)
            buffer.journal_segments.append(JournalSegment(segment_id, start_total, end_total))
        buffer.flushed_total = buffer.total_added
        for segment in buffer.retired_segments:
            self.segment_path(segment.segment_id).unlink(missing_ok=True)
        # A segment whose every transition has been overwritten can't contribute anymore. The live
        # transitions are a prefix (demonstrations) and a suffix: a segment holds some if an end does.
        live = [buffer.live(np.array([s.start_total, s.end_total - 1])).any() for s in buffer.journal_segments]
        buffer.retired_segments = [s for s, kept in zip(buffer.journal_segments, live) if not kept]
        buffer.journal_segments = [s for s, kept in zip(buffer.journal_segments, live) if kept]
        fsync_path(self.directory)

    def _write_segment(self, buffer: ReplayBuffer, segment_id: int, start_total: int, end_total: int) -> None:
        slots = buffer.slots(np.arange(start_total, end_total))
        write_bytes_atomically(self.segment_path(segment_id), lambda handle: np.savez_compressed(
            handle, start_total=np.int64(start_total), end_total=np.int64(end_total),
            **{name: getattr(buffer, name)[slots] for name in buffer.storage_fields}))

    def restore(self, buffer: ReplayBuffer, state: dict[str, Any]) -> None:
        """Rebuild ``buffer`` byte-identically from its small state and the live segments."""
        buffer.load_state_dict({**state, "storage": None})
        restored = 0
        for segment in buffer.journal_segments:
            restored += self._load_segment(buffer, segment)
        if restored != len(buffer):
            raise RuntimeError(f"journal restored {restored} transitions, buffer state expects {len(buffer)}")
        self._delete_unreferenced_segments(buffer)

    def _load_segment(self, buffer: ReplayBuffer, segment: JournalSegment) -> int:
        path = self.segment_path(segment.segment_id)
        if not path.is_file():
            raise FileNotFoundError(f"replay journal segment {path} needed by the checkpoint is missing")
        with np.load(path) as data:
            if (int(data["start_total"]), int(data["end_total"])) != (segment.start_total, segment.end_total):
                raise RuntimeError(f"{path} holds other transitions than the checkpoint expects")
            global_indices = np.arange(segment.start_total, segment.end_total)
            still_live = buffer.live(global_indices)
            slots = buffer.slots(global_indices[still_live])
            for name in buffer.storage_fields:
                getattr(buffer, name)[slots] = data[name][still_live]
        return int(still_live.sum())

    def _delete_unreferenced_segments(self, buffer: ReplayBuffer) -> None:
        """Drop segments written after the checkpoint (crash before it was saved) and leftovers."""
        referenced = {s.segment_id for s in buffer.journal_segments}
        for path in self.directory.iterdir():
            match = _SEGMENT_PATTERN.match(path.name)
            if match and int(match.group(1)) not in referenced:
                path.unlink()
            elif path.name.startswith(".segment_") and path.name.endswith(TEMP_SUFFIX):  # an unfinished write
                path.unlink()
        fsync_path(self.directory)
