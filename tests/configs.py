"""Learner configs by name, for the tests: a product preset or a registered experiment."""

from __future__ import annotations

from typing import Any

from sar_agent import presets
from sar_agent.dqn import ENCODERS, DQNConfig
from sar_agent.presets import PRESETS

EXPERIMENTS = presets.EXPERIMENTS_DIR  # the package's, as pytest imports it (the repository's sar_agent)
EXPERIMENT_NAMES = tuple(sorted(path.stem for path in EXPERIMENTS.glob("*.yaml")))
ALL_NAMES = (*PRESETS, *EXPERIMENT_NAMES)


def config_named(name: str, **overrides: Any) -> DQNConfig:
    return presets.config_named(name, EXPERIMENTS, **overrides)


def image_shape_for(name: str, shape: tuple[int, int, int]) -> tuple[int, int, int]:
    """``shape``, or the smallest square image the named config's encoder takes if ``shape`` is smaller."""
    side = ENCODERS[config_named(name).encoder]
    return shape if side <= min(shape[:2]) else (side, side, shape[2])


def is_recurrent(name: str) -> bool:
    return config_named(name).memory_size > 0


FEEDFORWARD_NAMES = tuple(name for name in ALL_NAMES if not is_recurrent(name))
RECURRENT_NAMES = tuple(name for name in ALL_NAMES if is_recurrent(name))
