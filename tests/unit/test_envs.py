"""DirectEnv: Gymnasium API, seeding, arena selection by options, step limits (no ROS)."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from sar_agent.envs import ArenaSequence, DirectEnv, task_for_episode
from sar_agent.task import ACTIONS, TaskConfig
from sar_sim.arena import generate_arena
from sar_sim.config import SimConfig

ACTION_SEQUENCE = [0, 1, 0, 3, 2, 0, 4, 0]


@pytest.fixture(scope="module")
def env() -> DirectEnv:
    environment = DirectEnv()
    yield environment
    environment.close()


def rollout(env: DirectEnv, actions: list[int]) -> list[tuple]:
    results = []
    for action in actions:
        obs, reward, terminated, truncated, info = env.step(action)
        results.append((obs.tobytes(), reward, terminated, truncated, info))
    return results


def test_check_env_passes_unwrapped() -> None:
    env = DirectEnv()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # any checker warning is a failure too
            check_env(env, skip_render_check=True)
    finally:
        env.close()


def test_spaces(env: DirectEnv) -> None:
    assert env.action_space.n == len(ACTIONS) == 5
    assert env.observation_space.shape == (39, 52, 3)
    assert env.observation_space.dtype == np.uint8
    obs, info = env.reset(seed=0)
    assert obs in env.observation_space
    assert obs.flags.c_contiguous
    for key in ("distance", "success", "arena_seed", "arena_index", "pose", "victim"):
        assert key in info
    assert env.stamp_ns > 0  # the sim clock is an attribute, not in info (it runs across resets)


def test_same_seed_same_episode(env: DirectEnv) -> None:
    first, first_info = env.reset(seed=11)
    run_a = rollout(env, ACTION_SEQUENCE)
    env.reset(seed=99)  # some history in between
    rollout(env, [0, 0, 1])
    second, second_info = env.reset(seed=11)
    run_b = rollout(env, ACTION_SEQUENCE)
    assert first.tobytes() == second.tobytes()
    assert first_info == second_info
    assert run_a == run_b  # images, rewards, flags and infos identical


def test_different_seed_different_episode(env: DirectEnv) -> None:
    first, info_a = env.reset(seed=1)
    second, info_b = env.reset(seed=2)
    assert first.tobytes() != second.tobytes()
    assert info_a["pose"] != info_b["pose"]


def test_plain_reset_takes_the_next_arena_of_the_seed(env: DirectEnv) -> None:
    _, info = env.reset(seed=4)
    assert (info["arena_seed"], info["arena_index"]) == (4, 0)
    _, info = env.reset()
    assert (info["arena_seed"], info["arena_index"]) == (4, 1)
    _, info = env.reset()
    assert (info["arena_seed"], info["arena_index"]) == (4, 2)


def test_options_pick_exactly_that_arena_regardless_of_history(env: DirectEnv) -> None:
    options = {"arena_seed": 7, "arena_index": 5}
    fresh = DirectEnv()
    try:
        reference, reference_info = fresh.reset(options=options)
    finally:
        fresh.close()
    env.reset(seed=3)
    rollout(env, [0, 1, 2])
    env.reset()
    obs, info = env.reset(options=options)
    assert obs.tobytes() == reference.tobytes()
    assert info == reference_info
    assert (info["arena_seed"], info["arena_index"]) == (7, 5)
    layout = generate_arena(SimConfig().arena, 7, 5)
    assert info["victim"] == pytest.approx(layout.victim_xy, abs=1e-6)
    # A seed passed as well does not override an explicit arena.
    obs, info = env.reset(seed=123, options=options)
    assert obs.tobytes() == reference.tobytes()
    assert (info["arena_seed"], info["arena_index"]) == (7, 5)


def test_arena_sequence_semantics() -> None:
    arenas = ArenaSequence()
    assert arenas.choose(None, None) == (0, 0)
    assert arenas.choose(None, None) == (0, 1)
    assert arenas.choose(5, None) == (5, 0)
    assert arenas.choose(None, {"arena_index": 9}) == (5, 9)
    assert arenas.choose(None, None) == (5, 10)
    assert arenas.choose(None, {"arena_seed": 2, "arena_index": 3}) == (2, 3)


def test_options_max_steps_truncates(env: DirectEnv) -> None:
    env.reset(options={"arena_seed": 0, "arena_index": 0, "max_steps": 4})
    flags = [env.step(3)[2:4] for _ in range(4)]  # turning on the spot cannot reach the victim
    assert flags == [(False, False)] * 3 + [(False, True)]
    # The limit holds for that episode only.
    env.reset(options={"arena_seed": 0, "arena_index": 0})
    assert not any(env.step(3)[3] for _ in range(5))


def test_task_for_episode() -> None:
    task = TaskConfig()
    assert task_for_episode(task, None) is task
    assert task_for_episode(task, {"arena_index": 3}) is task
    assert task_for_episode(task, {"max_steps": 400}).max_steps == 400
    assert task_for_episode(task, {"max_steps": 400}).reach_distance == task.reach_distance


def test_step_before_reset_raises() -> None:
    env = DirectEnv()
    try:
        with pytest.raises(RuntimeError):
            env.step(0)
        with pytest.raises(RuntimeError):
            env.step_async(0)
        env.reset(seed=0)
        with pytest.raises(RuntimeError):
            env.step_wait()  # no step_async before it
    finally:
        env.close()


def test_invalid_action_raises(env: DirectEnv) -> None:
    env.reset(seed=0)
    for action in (-1, 5, 17):
        with pytest.raises(ValueError):
            env.step(action)


def test_step_async_then_wait_equals_step(env: DirectEnv) -> None:
    env.reset(seed=21)
    via_step = rollout(env, [0, 1])
    env.reset(seed=21)
    via_async = []
    for action in (0, 1):
        env.step_async(action)
        obs, reward, terminated, truncated, info = env.step_wait()
        via_async.append((obs.tobytes(), reward, terminated, truncated, info))
    assert via_step == via_async


def test_reward_is_progress_towards_the_victim(env: DirectEnv) -> None:
    _, info = env.reset(seed=5)
    last = info["distance"]
    for action in (0, 0, 3, 0):
        _, reward, _, _, info = env.step(action)
        assert reward == pytest.approx(100.0 * (last - info["distance"]))
        assert info["distance"] == pytest.approx(math.dist(info["pose"][:2], info["victim"]))
        last = info["distance"]


def test_turn_left_turns_counter_clockwise_in_the_simulator(env: DirectEnv) -> None:
    def yaw_change(action: int) -> float:
        _, info = env.reset(options={"arena_seed": 1, "arena_index": 0})
        _, _, _, _, after = env.step(action)
        return math.remainder(after["pose"][2] - info["pose"][2], math.tau)

    names = [a.name for a in ACTIONS]
    assert yaw_change(names.index("turn_left")) > 0.1
    assert yaw_change(names.index("turn_right")) < -0.1
    assert yaw_change(names.index("forward_left")) > 0.1
    assert yaw_change(names.index("forward_right")) < -0.1
    assert abs(yaw_change(names.index("forward"))) < 0.05


def test_returned_observations_are_not_shared(env: DirectEnv) -> None:
    obs, _ = env.reset(seed=0)
    snapshot = obs.copy()
    step_obs = env.step(0)[0]
    assert not np.shares_memory(obs, step_obs)
    np.testing.assert_array_equal(obs, snapshot)
    rendered = env.render()
    assert rendered is not None and not np.shares_memory(rendered, step_obs)
    np.testing.assert_array_equal(rendered, step_obs)
