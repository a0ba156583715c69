"""Crash-safe checkpoint files for the DQN learner.

Run directory layout (one training run per directory)::

    run_dir/
        checkpoint.pt     latest learner checkpoint, replaced atomically at every episode end
        replay/           ReplayJournal segments (segment_000123.npz ...), see replay.py

The checkpoint holds everything small (networks, optimizer, counters, RNG states, the
replay buffer's bookkeeping); the big replay storage lives in the journal, which is
appended to incrementally instead of being rewritten at every episode end.

Loading always uses ``torch.load(..., weights_only=True)``: a checkpoint may only contain
tensors and plain Python containers/scalars (dict, list, tuple, str, int, float, bool,
None). No numpy arrays and no arbitrary objects, so a tampered file cannot run code.
"""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import numpy as np
import torch

from sar_agent.atomic import leftover_temp_files, write_atomically

CHECKPOINT_FILENAME = "checkpoint.pt"
REPLAY_DIRNAME = "replay"


def checkpoint_path(run_dir: Path) -> Path:
    """Where the run's single, always-latest checkpoint lives."""
    return Path(run_dir) / CHECKPOINT_FILENAME


def replay_journal_dir(run_dir: Path) -> Path:
    """Where the run's replay journal segments live."""
    return Path(run_dir) / REPLAY_DIRNAME


def latest_checkpoint(run_dir: Path) -> Path | None:
    """The checkpoint to resume from, or None for a fresh run."""
    path = checkpoint_path(run_dir)
    return path if path.is_file() else None


def save_checkpoint(path: Path, payload: dict[str, Any]) -> None:
    """Write ``payload`` so that ``path`` is always either the old or the new checkpoint
    (sar_agent.atomic: temp file, fsync, rename, fsync of the folder)."""
    write_atomically(Path(path), lambda temp: torch.save(payload, str(temp)))


def remove_interrupted_saves(path: Path) -> list[Path]:
    """Delete the hidden temp files of saves of ``path`` that never finished; returns them.

    A kill between the temp file's creation and the clean-up of a failed save leaves
    ``.checkpoint.pt.*.tmp`` behind (up to one checkpoint's size each). They are never loaded; a
    run that starts again in the same folder removes them, as the replay journal removes its own.
    """
    leftovers = leftover_temp_files(Path(path))  # none if the folder does not exist
    for leftover in leftovers:
        leftover.unlink(missing_ok=True)
    return leftovers


def load_checkpoint(path: Path) -> dict[str, Any]:
    """Load a checkpoint on CPU, refusing anything but tensors and plain containers."""
    payload = torch.load(Path(path), map_location="cpu", weights_only=True)
    if not isinstance(payload, dict):
        raise ValueError(f"checkpoint {path} does not hold a dict but {type(payload).__name__}")
    return payload


def generator_state(generator: np.random.Generator) -> dict[str, Any]:
    """A weights_only-safe copy of a numpy Generator's state.

    The bit generator state is a dict of str and (big, 128-bit) Python ints, which the
    weights_only unpickler accepts; the deep copy detaches it from the live generator.
    """
    return copy.deepcopy(generator.bit_generator.state)


def set_generator_state(generator: np.random.Generator, state: dict[str, Any]) -> None:
    """Restore a state produced by ``generator_state`` (bit generator types must match)."""
    expected = type(generator.bit_generator).__name__
    if state.get("bit_generator") != expected:
        raise ValueError(
            f"generator state is for {state.get('bit_generator')!r}, generator is {expected!r}"
        )
    generator.bit_generator.state = copy.deepcopy(state)
