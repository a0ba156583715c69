"""Camera-only DQN learner (pure PyTorch/numpy: no ROS, no gymnasium).

The modified DQN of Abdeh et al. 2021 and the stronger learners built on it, under one training
protocol and exploration schedule; ``sar_agent.presets`` holds the configurations.

Typical trainer loop (one env step)::

    action, q_values = learner.act(obs, epsilon_at(episode, cfg), first=step == 0)
    ...send action, wait for the simulator...
    learner.observe(obs, action, reward, next_obs, terminated, truncated)
    loss = learner.train_step_if_due()   # before waiting for the next observation

Everything the learner does is deterministic given ``cfg.seed`` on CPU with one thread,
and ``state_dict()``/``load_state_dict()`` resume bit-identically.
"""

from .config import (
    BASELINE_TEACHER,
    ENCODERS,
    MAP_TEACHERS,
    MIN_IMAGE_SIDE,
    PLANNER_TEACHER,
    SEARCH_TEACHER,
    TD_LOSSES,
    TEACHERS,
    DQNConfig,
    config_from_fields,
    epsilon_at,
    saved_config,
)
from .learner import DQNLearner
from .learning import BackgroundUpdate
from .losses import auxiliary_loss, large_margin_loss, random_shift, td_targets
from .networks import QNetwork, copy_weights, describe_network
from .persistence import STATE_FORMAT_VERSION
from .returns import NStepReturns, PendingStep
from .update_stats import UpdateMeans, UpdateMeter

__all__ = [
    "BASELINE_TEACHER", "ENCODERS", "MAP_TEACHERS", "MIN_IMAGE_SIDE", "PLANNER_TEACHER", "SEARCH_TEACHER",
    "STATE_FORMAT_VERSION", "TD_LOSSES",
    "TEACHERS", "BackgroundUpdate", "DQNConfig", "DQNLearner", "NStepReturns", "PendingStep", "QNetwork",
    "UpdateMeans", "UpdateMeter", "auxiliary_loss", "config_from_fields", "copy_weights", "describe_network",
    "epsilon_at", "large_margin_loss", "random_shift", "saved_config", "td_targets",
]
