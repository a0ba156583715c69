"""sar_agent.replays.OutcomeSpread: how much of a greedy rate replicas of one evaluation share."""

from __future__ import annotations

import math

import pytest

from sar_agent.replays import OutcomeSpread


def test_spread_of_two_replicas_by_hand() -> None:
    spread = OutcomeSpread.of([[1, 1, 0, 0], [1, 0, 0, 1]])
    assert spread.arenas == 4
    assert spread.replica_rates == [0.5, 0.5]
    assert spread.arena_counts == [2, 1, 0, 1]
    assert spread.arena_frequencies == [1.0, 0.5, 0.0, 0.5]
    assert spread.undecided_indices == [1, 3]
    assert spread.mean_rate == 0.5
    assert spread.undecided_arenas == 2
    assert spread.perturbation_se == pytest.approx(math.sqrt(0.25 + 0.25) / 4)
    assert spread.binomial_se == pytest.approx(math.sqrt(0.25 / 4))


def test_replicas_that_agree_leave_no_perturbation_error() -> None:
    spread = OutcomeSpread.of([[True, False, True]] * 3)
    assert spread.undecided_arenas == 0 and spread.perturbation_se == 0.0
    assert spread.mean_rate == pytest.approx(2 / 3) and spread.binomial_se > 0.0


@pytest.mark.parametrize("bad", [[], [[]], [[1, 0], [1]]])
def test_ragged_or_empty_outcomes_are_refused(bad: list) -> None:
    with pytest.raises(ValueError, match="same N >= 1 arenas"):
        OutcomeSpread.of(bad)
