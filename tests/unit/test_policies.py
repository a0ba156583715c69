"""The policies shipped in sar_agent/policies/: small, safe to load, and the preset they say they are."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import torch

from sar_agent.dqn import saved_config
from sar_agent.presets import make_config
from sar_agent.trainer import learner_from_checkpoint

POLICIES = Path(__file__).resolve().parents[2] / "sar_agent" / "policies"
SHIPPED = sorted(p.parent.name for p in POLICIES.glob("*/policy.pt"))


def test_the_strong_strong_nature_and_deploy_policies_are_shipped() -> None:
    assert {"strong", "strong_nature", "deploy"} <= set(SHIPPED)


@pytest.mark.parametrize("name", SHIPPED)
def test_a_shipped_policy_loads_safely_and_matches_its_preset(name: str) -> None:
    path = POLICIES / name / "policy.pt"
    assert path.stat().st_size <= 2 * 2**20  # weights and config only
    payload = torch.load(path, map_location="cpu", weights_only=True)  # tensors and plain containers only
    config = saved_config(payload["learner"]["config"])
    # The preset as its committed snapshot resolves it, with the run's seed.
    assert dataclasses.replace(config, seed=0) == make_config(name)
    learner = learner_from_checkpoint(path, make_config("paper"))
    action, q_values = learner.act(np.zeros(config.observation_shape, np.uint8), epsilon=0.0)
    assert 0 <= action < config.num_actions and np.isfinite(q_values).all()
    card = (POLICIES / name / "MODEL_CARD.md").read_text()
    for fact in ("training command", "seed", "commit", payload["trained"]["commit"]):
        assert fact in card, fact
