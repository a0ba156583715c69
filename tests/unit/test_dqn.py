"""DQN config, schedule, n-step returns, learning, determinism and exact resume."""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch

from sar_agent.checkpoint import load_checkpoint, save_checkpoint
from sar_agent.dqn import (
    DQNConfig,
    DQNLearner,
    QNetwork,
    auxiliary_loss,
    describe_network,
    epsilon_at,
    large_margin_loss,
    random_shift,
    saved_config,
    td_targets,
)
from sar_agent.presets import make_config
from sar_agent.replay import ReplayBatch, ReplayJournal, SequenceBatch
from sar_agent.task import AUX_TARGET_NAMES

from configs import FEEDFORWARD_NAMES, RECURRENT_NAMES, config_named, image_shape_for

torch.set_num_threads(1)

SMALL_SHAPE = (18, 24, 3)  # smallest convenient size for QNetwork's valid convolutions


def small_config(preset: str, **overrides: Any) -> DQNConfig:
    settings: dict[str, Any] = dict(
        image_shape=image_shape_for(preset, SMALL_SHAPE),
        buffer_size=40,
        batch_size=8,
        learning_starts=16,
        target_update_interval=10,
        train_frequency=1,  # the tests count one update per env step
        episodes_per_part=4,
        epsilon_decay_episodes=2,
        frame_stack=1,  # these tests feed single frames; stacking is tested in test_trainer
    )
    settings.update(overrides)
    return config_named(preset, **settings)


def image(value: int, shape: tuple[int, int, int] = SMALL_SHAPE) -> np.ndarray:
    return np.full(shape, value, dtype=np.uint8)


def random_image(seed: Any, shape: tuple[int, int, int] = SMALL_SHAPE) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 256, size=shape, dtype=np.uint8)


def stored_transitions(learner: DQNLearner) -> list[tuple[int, int, float, int, float]]:
    """(obs id, action, return, next_obs id, discount) for each stored transition, oldest first."""
    replay = learner.replay
    return [
        (
            int(replay.observations[i, 0, 0, 0]),
            int(replay.actions[i]),
            float(replay.rewards[i]),
            int(replay.next_observations[i, 0, 0, 0]),
            float(replay.discounts[i]),
        )
        for i in range(len(replay))
    ]


# ------------------------------------------------------------------ config
def test_make_config_overrides_and_rejects_unknowns() -> None:
    assert make_config("strong", seed=7).seed == 7
    assert make_config("paper", image_shape=[20, 30, 3]).image_shape == (20, 30, 3)
    with pytest.raises(ValueError, match="presets: paper, strong, strong_nature, strong_dr, deploy .*experiment"):
        make_config("rainbow")
    with pytest.raises(ValueError, match="lr"):
        make_config("paper", lr=1e-3)


@pytest.mark.parametrize(
    "override, message",
    [
        (dict(gamma=1.5), "gamma"),
        (dict(loss="l1"), "loss"),
        (dict(n_step=0), "n_step"),
        (dict(image_shape=(12, 16, 3)), "image_shape"),
        (dict(batch_size=64, buffer_size=32), "buffer_size"),
        (dict(epsilon_decay_episodes=60), "epsilon_decay_episodes"),
        (dict(max_grad_norm=0.0), "max_grad_norm"),
        (dict(reward_scale=0.0), "reward_scale"),
        (dict(seed=-1), "seed"),
        (dict(augment_shift=-1), "augment_shift"),
        (dict(augment_shift=9), "augment_shift"),
        (dict(step_cost=-0.1), "step_cost"),
        (dict(step_cost=math.inf), "step_cost"),
        (dict(stall_penalty=-1.0), "stall_penalty"),
        (dict(stall_penalty=math.nan), "stall_penalty"),
        (dict(demo_episodes=-1), "demo_episodes"),
        (dict(demo_margin=-0.1), "demo_margin"),
        (dict(demo_weight=math.nan), "demo_weight"),
        (dict(demo_pretrain_steps=-1), "demo_pretrain_steps"),
        (dict(demo_pretrain_steps=10), "demo_pretrain_steps must be 0 without demonstrations"),
    ],
)
def test_config_rejects_nonsense(override: dict[str, Any], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        make_config("paper", **override)


def test_describe_has_one_line_per_field() -> None:
    lines = make_config("strong").describe().splitlines()
    assert len(lines) == len(dataclasses.fields(DQNConfig))
    assert "n_step = 3" in lines and "preset = 'strong'" in lines


def test_describe_network_reports_parameter_count() -> None:
    for dueling in (False, True):
        net = QNetwork((39, 52, 3), 5, dueling)
        assert f"parameters = {net.parameter_count():,}" in describe_network(net)
        assert net(torch.zeros(2, 39, 52, 3, dtype=torch.uint8)).shape == (2, 5)


def test_the_nature_encoder_is_mnihs_and_takes_36_pixels_or_more() -> None:
    net = QNetwork((39, 52, 6), 5, dueling=True, encoder="nature")
    convolutions = [m for m in net.features if isinstance(m, torch.nn.Conv2d)]
    layers = [(c.out_channels, c.kernel_size[0], c.stride[0]) for c in convolutions]
    assert layers == [(32, 8, 4), (64, 4, 2), (64, 3, 1)]
    assert net.features[-2].out_features == 512  # then ReLU, then the dueling heads
    assert net(torch.zeros(2, 39, 52, 6, dtype=torch.uint8)).shape == (2, 5)
    assert net.parameter_count() != QNetwork((39, 52, 6), 5, dueling=True).parameter_count()
    with pytest.raises(ValueError, match="nature encoder needs H, W >= 36"):
        make_config("strong", encoder="nature", image_shape=(35, 52, 3))
    with pytest.raises(ValueError, match="encoder must be one of small, nature, got 'resnet'"):
        make_config("strong", encoder="resnet")


def test_the_small_encoder_keeps_its_initial_weights() -> None:
    """Adding the encoder choice left every earlier run's initial Q-network as it was."""
    weights = DQNLearner(make_config("strong")).online.state_dict().values()
    digest = hashlib.sha256(b"".join(w.numpy().tobytes() for w in weights)).hexdigest()
    assert digest.startswith("45b755bb3c8f0ed1")


def test_dueling_q_is_value_plus_centred_advantage() -> None:
    torch.manual_seed(0)
    net = QNetwork(SMALL_SHAPE, 4, dueling=True)
    images = torch.from_numpy(np.stack([random_image(i) for i in range(3)]))
    features = net.features(images.permute(0, 3, 1, 2).float() / 255.0)
    advantages = net.advantage_head(features)
    expected = net.value_head(features) + advantages - advantages.mean(dim=1, keepdim=True)
    assert torch.allclose(net(images), expected)


# ---------------------------------------------------------------- schedule
def test_epsilon_schedule_over_eight_parts() -> None:
    cfg = make_config("paper")
    for part in range(8):
        start = part * 50
        assert epsilon_at(start, cfg) == 1.0
        assert epsilon_at(start + 25, cfg) == pytest.approx(0.1)
        assert epsilon_at(start + 49, cfg) == pytest.approx(0.1)
        # Linear: episode 12 and 13 straddle the midpoint 12.5 where epsilon is 0.55.
        midpoint = (epsilon_at(start + 12, cfg) + epsilon_at(start + 13, cfg)) / 2
        assert midpoint == pytest.approx(0.55)
        assert epsilon_at(start + 1, cfg) == pytest.approx(1.0 - 0.9 / 25)
    assert epsilon_at(399, cfg) == pytest.approx(0.1)
    with pytest.raises(ValueError):
        epsilon_at(-1, cfg)


# ------------------------------------------------------------ n-step returns
def test_n_step_returns_with_termination_and_truncation() -> None:
    learner = DQNLearner(small_config("paper", n_step=3, gamma=0.5, buffer_size=64))
    # Image value = step id so stored transitions are identifiable.
    # Episode A: rewards 1..5, terminated on the 5th step.
    for t, reward in enumerate([1.0, 2.0, 3.0, 4.0, 5.0]):
        learner.observe(image(t), 0, reward, image(t + 1), terminated=(t == 4), truncated=False)
    # Episode B: rewards 1, 1, truncated on the 2nd step (shorter than n).
    for t, reward in enumerate([1.0, 1.0]):
        learner.observe(image(10 + t), 1, reward, image(11 + t), terminated=False, truncated=(t == 1))
    assert stored_transitions(learner) == [
        (0, 0, 1 + 0.5 * 2 + 0.25 * 3, 3, 0.125),  # full 3-step window
        (1, 0, 2 + 0.5 * 3 + 0.25 * 4, 4, 0.125),
        (2, 0, 3 + 0.5 * 4 + 0.25 * 5, 5, 0.0),  # termination: no bootstrap
        (3, 0, 4 + 0.5 * 5, 5, 0.0),
        (4, 0, 5.0, 5, 0.0),
        (10, 1, 1 + 0.5 * 1, 12, 0.25),  # truncation: bootstrap gamma^k from last next_obs
        (11, 1, 1.0, 12, 0.5),
    ]
    assert (learner.env_steps, learner.episodes_done) == (7, 2)
    assert not learner.pending


def test_one_step_with_reward_scale() -> None:
    learner = DQNLearner(small_config("strong", n_step=1))
    learner.observe(image(1), 3, 5.0, image(2), terminated=False, truncated=False)
    learner.observe(image(2), 4, -1.0, image(3), terminated=True, truncated=False)
    assert stored_transitions(learner) == [
        (1, 3, pytest.approx(0.5), 2, pytest.approx(learner.cfg.gamma)),
        (2, 4, pytest.approx(-0.1), 3, 0.0),
    ]


def test_step_cost_is_subtracted_before_scaling_in_n_step_returns() -> None:
    learner = DQNLearner(small_config("strong_slack", n_step=2))  # step_cost 0.5, reward_scale 0.1
    gamma = learner.cfg.gamma
    learner.observe(image(1), 0, 5.0, image(2), terminated=False, truncated=False)
    learner.observe(image(2), 1, 0.0, image(3), terminated=False, truncated=False)
    learner.observe(image(3), 2, 2.0, image(4), terminated=True, truncated=False)
    assert stored_transitions(learner) == [
        (1, 0, pytest.approx(0.45 - 0.05 * gamma), 3, pytest.approx(gamma**2)),
        (2, 1, pytest.approx(-0.05 + 0.15 * gamma), 4, 0.0),
        (3, 2, pytest.approx(0.15), 4, 0.0),
    ]


def test_stall_penalty_costs_only_the_stalled_steps_of_n_step_returns() -> None:
    learner = DQNLearner(small_config("strong", n_step=2))  # stall_penalty 2, reward_scale 0.1
    gamma = learner.cfg.gamma
    learner.observe(image(1), 0, 5.0, image(2), terminated=False, truncated=False)
    learner.observe(image(2), 1, 0.0, image(3), terminated=False, truncated=False, stalled=True)
    learner.observe(image(3), 2, 2.0, image(4), terminated=True, truncated=False)
    assert stored_transitions(learner) == [
        (1, 0, pytest.approx(0.5 - 0.2 * gamma), 3, pytest.approx(gamma**2)),
        (2, 1, pytest.approx(-0.2 + 0.2 * gamma), 4, 0.0),
        (3, 2, pytest.approx(0.2), 4, 0.0),
    ]


def test_without_stall_penalty_a_stall_changes_nothing() -> None:
    plain = DQNLearner(small_config("strong_nostall", n_step=1))
    flagged = DQNLearner(small_config("strong_nostall", n_step=1))
    plain.observe(image(1), 0, 3.0, image(2), terminated=False, truncated=False)
    flagged.observe(image(1), 0, 3.0, image(2), terminated=False, truncated=False, stalled=True)
    assert stored_transitions(plain) == stored_transitions(flagged)


# ---------------------------------------------------------------- learning
def fixed_batch(size: int = 32, num_actions: int = 5, shape: tuple[int, int, int] = SMALL_SHAPE,
                aux_size: int = 0) -> ReplayBatch:
    rng = np.random.default_rng(0)
    batch = ReplayBatch(
        observations=torch.from_numpy(rng.integers(0, 256, (size, *shape), dtype=np.uint8)),
        actions=torch.from_numpy(rng.integers(0, num_actions, size)),
        rewards=torch.from_numpy(rng.uniform(-1, 1, size).astype(np.float32)),
        next_observations=torch.from_numpy(rng.integers(0, 256, (size, *shape), dtype=np.uint8)),
        discounts=torch.from_numpy(rng.choice([0.0, 0.99], size).astype(np.float32)),
    )
    if not aux_size:
        return batch
    bearings = rng.uniform(-math.pi, math.pi, size)
    aux = np.stack([np.cos(bearings), np.sin(bearings), rng.uniform(0, 1.4, size), np.abs(bearings) < 0.42], axis=1)
    return batch._replace(aux_targets=torch.from_numpy(aux.astype(np.float32)))


@pytest.mark.parametrize("preset", FEEDFORWARD_NAMES)
def test_loss_falls_on_a_fixed_batch(preset: str) -> None:
    # Unshifted, so the batch stays fixed (augmentation has its own tests below).
    learner = DQNLearner(small_config(preset, learning_rate=1e-3, augment_shift=0))
    batch = fixed_batch(shape=learner.cfg.observation_shape, aux_size=learner.aux_size)  # stacked: k frames
    losses = [learner.train_step(batch) for _ in range(100)]
    assert losses[-1] < 0.2 * losses[0]
    assert learner.gradient_steps == 100


def test_td_targets_double_q_hand_case() -> None:
    rewards = torch.tensor([1.0, 1.0])
    discounts = torch.tensor([0.5, 0.0])
    next_q_online = torch.tensor([[1.0, 5.0, 2.0], [9.0, 0.0, 0.0]])
    next_q_target = torch.tensor([[10.0, 3.0, 7.0], [4.0, 8.0, 0.0]])
    # Double: online picks action 1 (5.0); target values it 3.0 -> 1 + 0.5 * 3.
    double = td_targets(rewards, discounts, next_q_online, next_q_target, double_q=True)
    # Vanilla: target's own max 10.0 -> 1 + 0.5 * 10. Discount 0 ignores next values.
    vanilla = td_targets(rewards, discounts, next_q_online, next_q_target, double_q=False)
    assert double.tolist() == [2.5, 1.0]
    assert vanilla.tolist() == [6.0, 1.0]


@pytest.mark.parametrize("preset", FEEDFORWARD_NAMES)
def test_train_step_loss_matches_hand_computed_target(preset: str) -> None:
    learner = DQNLearner(small_config(preset, augment_shift=0))  # the hand computation sees raw images
    batch = fixed_batch(8, shape=learner.cfg.observation_shape, aux_size=learner.aux_size)
    with torch.no_grad():
        learner.sync_target()
        for p in learner.target.parameters():  # make online and target disagree
            p.add_(0.05 * torch.randn_like(p))
        next_online = learner.online(batch.next_observations)
        next_target = learner.target(batch.next_observations)
        if learner.cfg.double_q:
            best = next_online.argmax(dim=1)
        else:
            best = next_target.argmax(dim=1)
        targets = batch.rewards + batch.discounts * next_target[torch.arange(8), best]
        q_taken = learner.online(batch.observations)[torch.arange(8), batch.actions]
        loss_fn = torch.nn.functional.smooth_l1_loss if learner.cfg.loss == "huber" else torch.nn.functional.mse_loss
        expected = loss_fn(q_taken, targets).item()
        if learner.aux_size:  # the TD loss plus the weighted auxiliary loss
            assert batch.aux_targets is not None
            aux_predictions = learner.online.forward_with_aux(batch.observations)[1]
            expected += learner.cfg.aux_weight * auxiliary_loss(aux_predictions, batch.aux_targets).item()
    assert learner.train_step(batch) == pytest.approx(expected, rel=1e-6)


def feed_random_steps(learner: DQNLearner, count: int, start: int = 0) -> list[float | None]:
    losses = []
    for t in range(start, start + count):
        learner.observe(random_image(t), t % 5, 1.0, random_image(t + 1), terminated=False, truncated=False)
        losses.append(learner.train_step_if_due())
    return losses


def weights_equal(a: torch.nn.Module, b: torch.nn.Module) -> bool:
    return all(torch.equal(x, y) for x, y in zip(a.state_dict().values(), b.state_dict().values()))


def test_target_copied_exactly_when_due_and_differs_between_copies() -> None:
    learner = DQNLearner(small_config("paper", learning_starts=8, target_update_interval=5, n_step=1))
    for t in range(1, 26):
        loss = feed_random_steps(learner, 1, start=t)[0]
        assert (loss is not None) == (t >= 8)
        if t % 5 == 0:
            assert weights_equal(learner.online, learner.target), t
        elif t >= 9:  # trained since the last copy
            assert not weights_equal(learner.online, learner.target), t
    assert learner.last_target_sync_env_step == 25


def test_target_copy_happens_even_without_training() -> None:
    learner = DQNLearner(small_config("paper", learning_starts=10_000, target_update_interval=3))
    with torch.no_grad():
        next(learner.online.parameters()).add_(1.0)
    assert feed_random_steps(learner, 2) == [None, None]
    assert not weights_equal(learner.online, learner.target)
    feed_random_steps(learner, 1, start=2)
    assert weights_equal(learner.online, learner.target)


def test_train_step_if_due_respects_frequency_and_is_idempotent_per_step() -> None:
    learner = DQNLearner(small_config("paper", learning_starts=8, train_frequency=4))
    losses = feed_random_steps(learner, 20)
    assert [t + 1 for t, loss in enumerate(losses) if loss is not None] == [8, 12, 16, 20]
    assert learner.train_step_if_due() is None  # second call for env step 20


def test_act_greedy_and_uniform() -> None:
    learner = DQNLearner(small_config("paper"))
    obs = random_image(3)
    action, q_values = learner.act(obs, epsilon=0.0)
    with torch.no_grad():
        expected_q = learner.online(torch.from_numpy(obs)[None])[0].numpy()
    assert q_values.dtype == np.float32 and q_values.shape == (5,)
    np.testing.assert_array_equal(q_values, expected_q)
    assert action == int(np.argmax(q_values))
    assert all(learner.act(obs, 0.0)[0] == action for _ in range(20))
    counts = np.bincount([learner.act(obs, 1.0)[0] for _ in range(2000)], minlength=5)
    assert counts.min() > 300 and counts.max() < 500  # expected 400 each


def test_act_rejects_wrong_observation() -> None:
    learner = DQNLearner(small_config("paper"))
    with pytest.raises(ValueError, match="uint8"):
        learner.act(np.zeros(SMALL_SHAPE, dtype=np.float32), 0.0)


@pytest.mark.parametrize("recurrent", [False, True], ids=["feedforward", "recurrent"])
def test_act_batch_acts_as_each_robot_acting_alone(recurrent: bool) -> None:
    """One forward pass for three robots: the same actions, Q-values (to float rounding), draws and
    (recurrent) per-robot states as three act() calls in robot order; robot 1 starts an episode
    part-way, so its state restarts from zero while the others carry theirs."""
    config = recurrent_config() if recurrent else small_config("strong")
    together, alone = DQNLearner(config), DQNLearner(config)
    shape = config.observation_shape
    for step in range(6):
        observations = [random_image((step, robot), shape) for robot in range(3)]
        epsilons = [0.0, 0.5, 1.0]
        firsts = [step == 0, step in (0, 3), step == 0]
        batched = together.act_batch(observations, epsilons, [0, 1, 2], firsts)
        single = [alone.act(obs, eps, robot, first)
                  for robot, (obs, eps, first) in enumerate(zip(observations, epsilons, firsts))]
        assert [a for a, _ in batched] == [a for a, _ in single]
        for (_, q_batched), (_, q_single) in zip(batched, single):
            np.testing.assert_allclose(q_batched, q_single, rtol=1e-5, atol=1e-6)
    assert together.act_rng.bit_generator.state == alone.act_rng.bit_generator.state
    assert together.memory_states.keys() == alone.memory_states.keys() == ({0, 1, 2} if recurrent else set())
    for robot, state in together.memory_states.items():
        torch.testing.assert_close(state, alone.memory_states[robot])


def test_act_batch_refuses_ragged_or_repeated_robots() -> None:
    learner = DQNLearner(small_config("strong"))
    obs = random_image(0, learner.cfg.observation_shape)
    with pytest.raises(ValueError, match="one epsilon, robot and first flag per observation"):
        learner.act_batch([obs, obs], [0.0], [0, 1], [True, True])
    with pytest.raises(ValueError, match="one epsilon, robot and first flag per observation"):
        learner.act_batch([], [], [], [])
    with pytest.raises(ValueError, match="each robot acts once per call"):
        learner.act_batch([obs, obs], [0.0, 0.0], [1, 1], [True, True])


# -------------------------------------------------- determinism and resume
def episode_plan(episode: int) -> tuple[int, str]:
    """Length and ending of scripted episode ``episode``: all three endings occur."""
    return 5 + (episode * 7) % 9, ("terminated", "truncated")[episode % 2]


def scripted_aux_target(episode: int, step: int) -> tuple[float, ...] | None:
    """Ground truth for a scripted step: a victim bearing per (episode, step); unknown every 5th step."""
    if step % 5 == 4:
        return None
    bearing = math.remainder(0.7 * episode + 0.3 * step, math.tau)
    return math.cos(bearing), math.sin(bearing), 0.1 * step, float(abs(bearing) < 0.42)


def run_scripted_episodes(
    learner: DQNLearner, episodes: range, journal: ReplayJournal | None = None, demonstrations: int = 0
) -> list[tuple[int, bytes, float | None]]:
    """Drive the learner like the trainer does; record (action, q bytes, loss) per step.

    Observations depend only on (episode, step); rewards depend on the chosen action,
    so any divergence in acting shows up in later losses too. Episodes before ``demonstrations``
    are stored as demonstrations.
    """
    record = []
    for episode in episodes:
        length, ending = episode_plan(episode)
        epsilon = epsilon_at(episode, learner.cfg)
        for step in range(length):
            obs = random_image((episode, step))
            action, q_values = learner.act(obs, epsilon, first=step == 0)
            last = step == length - 1
            reward = 1.0 if action == step % 5 else -0.1
            learner.observe(
                obs, action, reward, random_image((episode, step + 1)),
                terminated=last and ending == "terminated", truncated=last and ending == "truncated",
                aux_target=scripted_aux_target(episode, step), demonstration=episode < demonstrations,
            )
            record.append((action, q_values.tobytes(), learner.train_step_if_due()))
        learner.settle()  # as the trainer does at every episode end (async_update)
        if journal is not None:
            journal.flush(learner.replay, segment_id=episode)
    return record


def test_same_seed_gives_identical_actions_losses_and_weights() -> None:
    first, second = DQNLearner(small_config("strong")), DQNLearner(small_config("strong"))
    record_first = run_scripted_episodes(first, range(6))
    record_second = run_scripted_episodes(second, range(6))
    assert record_first == record_second
    assert sum(loss is not None for _, _, loss in record_first) > 10
    assert weights_equal(first.online, second.online) and weights_equal(first.target, second.target)
    other_seed = run_scripted_episodes(DQNLearner(small_config("strong", seed=1)), range(6))
    assert other_seed != record_first


@pytest.mark.parametrize("preset, use_journal", [("strong", True), ("paper", False), ("strong_augmented", True),
                                                 ("strong_aux", True), ("strong_aux", False)])
def test_resume_from_checkpoint_is_bit_identical(tmp_path: Path, preset: str, use_journal: bool) -> None:
    cfg = small_config(preset)
    total_episodes, stop_after = range(12), 6
    uninterrupted = DQNLearner(cfg)
    reference = run_scripted_episodes(uninterrupted, total_episodes)

    journal = ReplayJournal(tmp_path / "replay") if use_journal else None
    interrupted = DQNLearner(cfg)
    before = run_scripted_episodes(interrupted, range(stop_after), journal)
    assert interrupted.replay.full  # the ring has wrapped: restore must honour slots
    save_checkpoint(tmp_path / "checkpoint.pt", interrupted.state_dict(include_replay_storage=not use_journal))
    del interrupted

    torch.manual_seed(12345)  # a fresh process would start from other RNG states
    resumed = DQNLearner(cfg)
    saved = load_checkpoint(tmp_path / "checkpoint.pt")
    resumed.load_state_dict(saved, journal=ReplayJournal(tmp_path / "replay") if use_journal else None)
    # Nothing in training draws from torch's RNG today, so check its restore directly.
    assert torch.equal(torch.get_rng_state(), saved["torch_rng"])
    after = run_scripted_episodes(resumed, range(stop_after, total_episodes[-1] + 1), journal)

    assert before + after == reference
    assert weights_equal(resumed.online, uninterrupted.online)
    assert weights_equal(resumed.target, uninterrupted.target)
    assert resumed.gradient_steps == uninterrupted.gradient_steps
    assert resumed.env_steps == uninterrupted.env_steps


def test_resume_restores_pending_n_step_items(tmp_path: Path) -> None:
    """A mid-episode state (pending n-step steps) also round-trips exactly."""
    cfg = small_config("strong")
    learner = DQNLearner(cfg)
    feed_random_steps(learner, 2)
    assert len(learner.pending) == 2
    save_checkpoint(tmp_path / "checkpoint.pt", learner.state_dict())
    resumed = DQNLearner(cfg)
    resumed.load_state_dict(load_checkpoint(tmp_path / "checkpoint.pt"))
    assert feed_random_steps(resumed, 30, start=2) == feed_random_steps(learner, 30, start=2)
    assert stored_transitions(resumed) == stored_transitions(learner)


def test_load_refuses_config_mismatch_and_missing_journal(tmp_path: Path) -> None:
    learner = DQNLearner(small_config("paper"))
    with pytest.raises(ValueError, match="seed: checkpoint=0 current=1"):
        DQNLearner(small_config("paper", seed=1)).load_state_dict(learner.state_dict())
    ReplayJournal(tmp_path).flush(learner.replay, segment_id=0)
    with pytest.raises(ValueError, match="ReplayJournal"):
        DQNLearner(small_config("paper")).load_state_dict(learner.state_dict(include_replay_storage=False))


def test_async_update_acts_with_the_previous_update_until_it_lands() -> None:
    learner = DQNLearner(small_config("strong", n_step=1, async_update=True, target_update_interval=1000))
    initial = copy.deepcopy(learner.online)
    step = 0
    while not learner._train_due():
        learner.observe(random_image((0, step)), step % 5, 1.0, random_image((0, step + 1)), False, False)
        learner.act(random_image((0, step)), 0.0)
        step += 1
    assert learner.background.worker is None  # acting alone (e.g. an evaluation) starts no worker thread
    assert learner.train_step_if_due() is None  # launched in the worker: no loss has landed yet
    assert learner.background.worker is not None
    assert weights_equal(learner.actor, initial)  # act() still uses the weights before the update
    loss = learner.settle()
    assert loss is not None and math.isfinite(loss)
    assert weights_equal(learner.actor, learner.online) and not weights_equal(learner.actor, initial)
    assert learner.gradient_steps == 1 and learner.settle() is None
    with pytest.raises(RuntimeError, match="settle"):
        learner.observe(random_image((0, step)), 0, 1.0, random_image((0, step + 1)), False, False)
        learner.train_step_if_due()
        learner.state_dict()


def test_random_shift_crops_the_edge_padded_image() -> None:
    images = torch.from_numpy(np.stack([random_image(k, (6, 8, 6)) for k in range(64)]))
    shifted = random_shift(images, 2, np.random.default_rng(0))
    assert shifted.shape == images.shape and shifted.dtype == torch.uint8
    padded = np.pad(images.numpy(), ((0, 0), (2, 2), (2, 2), (0, 0)), mode="edge")
    offsets = set()
    for k in range(len(images)):
        # Exactly one offset reproduces the sample, with every channel (both stacked frames) moved alike.
        matches = [(dy, dx) for dy in range(5) for dx in range(5)
                   if np.array_equal(shifted[k].numpy(), padded[k, dy:dy + 6, dx:dx + 8])]
        assert len(matches) == 1, k
        offsets.add(matches[0])
    assert len(offsets) > 15  # offsets spread over the 25 possible ones
    assert torch.equal(random_shift(images, 0, np.random.default_rng(0)), images)
    again = random_shift(images, 2, np.random.default_rng(0))
    assert torch.equal(again, shifted)  # a seeded generator decides the shifts
    flat = torch.full((4, 6, 8, 3), 77, dtype=torch.uint8)
    assert torch.equal(random_shift(flat, 2, np.random.default_rng(1)), flat)  # nothing new enters


def test_augmentation_changes_updates_only() -> None:
    plain = DQNLearner(small_config("strong_nostall"))
    augmented = DQNLearner(small_config("strong_augmented"))
    assert (plain.cfg.augment_shift, augmented.cfg.augment_shift) == (0, 2)
    batch = fixed_batch(shape=plain.cfg.observation_shape)
    obs = random_image(3)
    assert np.array_equal(plain.act(obs, 0.0)[1], augmented.act(obs, 0.0)[1])  # same init, raw image
    before = copy.deepcopy(augmented.augment_rng.bit_generator.state)
    assert plain.train_step(batch) != augmented.train_step(batch)
    assert augmented.augment_rng.bit_generator.state != before
    untouched = copy.deepcopy(plain.augment_rng.bit_generator.state)
    plain.train_step(batch)
    assert plain.augment_rng.bit_generator.state == untouched  # off: no draw at all


def test_checkpoint_from_before_a_new_field_still_loads() -> None:
    """A field added with a default (augment_shift) is missing from older checkpoints' configs."""
    learner = DQNLearner(small_config("strong"))
    feed_random_steps(learner, 30)
    state = learner.state_dict()
    del state["config"]["augment_shift"], state["augment_rng"]
    resumed = DQNLearner(small_config("strong"))
    resumed.load_state_dict(state)
    assert weights_equal(resumed.online, learner.online)
    with pytest.raises(ValueError, match="augment_shift: checkpoint=0 current=2"):
        DQNLearner(small_config("strong_augmented")).load_state_dict(state)


def test_a_checkpoint_loads_by_its_fields_not_by_its_preset_name() -> None:
    # A preset renamed (`strong_stall` became `strong`, and the `strong` of before `strong_nostall`):
    # its checkpoints load by their fields.
    learner = DQNLearner(small_config("strong"))
    feed_random_steps(learner, 30)
    renamed = learner.state_dict()
    renamed["config"]["preset"] = "strong_stall"  # a name no longer in PRESETS
    assert saved_config(renamed["config"]) == dataclasses.replace(learner.cfg, preset="strong_stall")
    resumed = DQNLearner(small_config("strong"))
    resumed.load_state_dict(renamed)
    assert weights_equal(resumed.online, learner.online)

    before = DQNLearner(small_config("strong_nostall"))
    feed_random_steps(before, 30)
    old = before.state_dict()
    old["config"]["preset"] = "strong"
    del old["config"]["stall_penalty"]  # trained before the field existed
    assert saved_config(old["config"]).stall_penalty == 0.0  # not today's `strong` preset's 2.0
    DQNLearner(small_config("strong_nostall")).load_state_dict(old)
    with pytest.raises(ValueError, match="stall_penalty: checkpoint=0.0 current=2.0"):
        DQNLearner(small_config("strong")).load_state_dict(old)
    with pytest.raises(ValueError, match="does not know"):
        saved_config({**old["config"], "rainbow": True})


# --- auxiliary head (aux_weight) --------------------------------------------------------------
def test_aux_head_exists_only_with_aux_weight_and_leaves_the_q_network_as_it_was() -> None:
    plain, with_aux = DQNLearner(small_config("strong")), DQNLearner(small_config("strong_aux"))
    assert plain.online.aux_head is None and plain.aux_size == 0 and plain.replay.aux_size == 0
    assert with_aux.aux_size == with_aux.replay.aux_size == len(AUX_TARGET_NAMES)
    plain_weights = plain.online.state_dict()
    aux_weights = with_aux.online.state_dict()
    assert set(aux_weights) - set(plain_weights) == {name for name in aux_weights if name.startswith("aux_head.")}
    # Same seed: the Q-network starts from the same weights, with or without the head.
    assert all(torch.equal(plain_weights[name], aux_weights[name]) for name in plain_weights)
    obs = random_image(3)
    assert np.array_equal(plain.act(obs, 0.0)[1], with_aux.act(obs, 0.0)[1])
    with pytest.raises(RuntimeError, match="no auxiliary head"):
        plain.online.forward_with_aux(torch.from_numpy(obs)[None])


def test_auxiliary_loss_hand_case_and_unknown_ground_truth_is_left_out() -> None:
    predictions = torch.tensor([[1.0, 0.0, 0.5, 0.0], [0.0, 0.0, 0.0, 2.0], [9.0, 9.0, 9.0, 9.0]])
    targets = torch.tensor([[1.0, 0.0, 0.5, 1.0], [0.0, 1.0, 0.3, 1.0], [math.nan] * 4])
    # Known rows 0 and 1: squared errors 0,0,0 and 0,1,0.09 over 6 values; BCE of logits 0 and 2 against 1.
    expected = (1.0 + 0.09) / 6 + (math.log(2.0) + math.log(1.0 + math.exp(-2.0))) / 2
    assert float(auxiliary_loss(predictions, targets)) == pytest.approx(expected, rel=1e-6)
    unknown = torch.full((2, 4), math.nan)
    assert float(auxiliary_loss(predictions[:2], unknown)) == 0.0


def test_aux_head_learns_the_victim_bearing_that_the_image_shows() -> None:
    """A toy camera: the victim's bearing is where a bright column is; the head learns to read it."""
    learner = DQNLearner(small_config("strong_aux", learning_rate=1e-3, buffer_size=400, learning_starts=32))
    rng = np.random.default_rng(0)
    width = SMALL_SHAPE[1]

    def sample() -> tuple[np.ndarray, tuple[float, ...]]:
        column = int(rng.integers(0, width))
        obs = np.zeros(SMALL_SHAPE, np.uint8)
        obs[:, column] = 255
        bearing = (width / 2 - column) / width * 0.84  # left of centre: positive (REP 103)
        return obs, (math.cos(bearing), math.sin(bearing), 0.5, float(abs(bearing) < 0.2))

    for _ in range(400):
        obs, aux = sample()
        learner.observe(obs, 0, 0.0, obs, terminated=False, truncated=True, aux_target=aux)
    held_out = [sample() for _ in range(64)]
    images = torch.from_numpy(np.stack([obs for obs, _ in held_out]))
    truth = torch.tensor([aux for _, aux in held_out], dtype=torch.float32)

    def held_out_loss() -> float:
        with torch.no_grad():
            return float(auxiliary_loss(learner.online.forward_with_aux(images)[1], truth))

    before = held_out_loss()
    for _ in range(300):
        learner.train_step(learner.replay.sample(32))
    assert held_out_loss() < 0.3 * before


# --- recurrent Q-network (memory_size) ----------------------------------------------------------
def recurrent_config(**overrides: Any) -> DQNConfig:
    settings: dict[str, Any] = dict(memory_size=16, batch_size=4, sequence_length=3, burn_in=2)
    settings.update(overrides)
    return small_config("strong_recurrent", **settings)


def fixed_sequences(count: int, steps: int, shape: tuple[int, int, int], num_actions: int = 5) -> SequenceBatch:
    """Random sequences; the first two steps of sequence 0 and the first one of sequence 1 are padding."""
    rng = np.random.default_rng(1)
    valid = np.ones((count, steps), dtype=bool)
    valid[0, :2] = False
    valid[1, :1] = False
    return SequenceBatch(
        observations=torch.from_numpy(rng.integers(0, 256, (count, steps, *shape), dtype=np.uint8)),
        actions=torch.from_numpy(rng.integers(0, num_actions, (count, steps))),
        rewards=torch.from_numpy(rng.uniform(-1, 1, (count, steps)).astype(np.float32)),
        next_observations=torch.from_numpy(rng.integers(0, 256, (count, steps, *shape), dtype=np.uint8)),
        discounts=torch.from_numpy(rng.choice([0.0, 0.9], (count, steps)).astype(np.float32)),
        valid=torch.from_numpy(valid),
    )


def test_the_experiments_registry_has_a_recurrent_learner() -> None:
    assert "strong_recurrent" in RECURRENT_NAMES and "deploy_search_recurrent" in RECURRENT_NAMES


def test_unroll_equals_stepping_with_the_state_reset_where_asked() -> None:
    torch.manual_seed(0)
    net = QNetwork((18, 24, 6), 5, dueling=True, memory_size=8)
    images = torch.from_numpy(np.random.default_rng(0).integers(0, 256, (3, 5, 18, 24, 6), dtype=np.uint8))
    resets = torch.zeros(3, 5, dtype=torch.bool)
    resets[1, 2] = True  # sequence 1 starts again at its third step
    q_values, states = net.unroll(images, resets)
    for n in range(3):
        state = net.initial_state(1)
        for t in range(5):
            if resets[n, t]:
                state = net.initial_state(1)
            q_step, state = net.step(images[n, t][None], state)
            torch.testing.assert_close(q_step[0], q_values[n, t])
            torch.testing.assert_close(state[0], states[n, t])
    with pytest.raises(RuntimeError, match="step"):
        net(images[:, 0])


def test_recurrent_config_refuses_what_it_does_not_implement() -> None:
    with pytest.raises(ValueError, match="aux_weight must be 0 with memory_size"):
        make_config("strong", memory_size=8, aux_weight=1.0)
    with pytest.raises(ValueError, match="augment_shift must be 0 with memory_size"):
        make_config("strong", memory_size=8, augment_shift=2)
    with pytest.raises(ValueError, match="memory_size"):
        make_config("strong", memory_size=-1)
    with pytest.raises(ValueError, match="sequence_length"):
        make_config("strong", memory_size=8, sequence_length=0)
    with pytest.raises(ValueError, match="demo_episodes must be 0 with memory_size"):
        make_config("strong", memory_size=8, demo_episodes=2)


def test_a_recurrent_learner_remembers_within_an_episode_and_forgets_at_its_start() -> None:
    learner = DQNLearner(recurrent_config())
    first, other = random_image(1), random_image(2)
    q_start = learner.act(first, 0.0, first=True)[1]
    q_later = learner.act(first, 0.0)[1]  # the same image after one step: another state
    assert not np.array_equal(q_start, q_later)
    assert np.array_equal(learner.act(first, 0.0, first=True)[1], q_start)  # a new episode starts afresh
    # Each robot has its own state: robot 1's episode leaves robot 0's where it was.
    learner.act(other, 0.0, robot=1, first=True)
    learner.act(other, 0.0, robot=1)
    assert np.array_equal(learner.act(first, 0.0, robot=0)[1], q_later)


def test_recurrent_loss_matches_a_step_by_step_hand_computation() -> None:
    learner = DQNLearner(recurrent_config())
    cfg = learner.cfg
    batch = fixed_sequences(cfg.batch_size, cfg.burn_in + cfg.sequence_length, cfg.observation_shape)
    with torch.no_grad():
        learner.sync_target()
        for p in learner.target.parameters():  # make online and target disagree
            p.add_(0.05 * torch.randn_like(p))
        errors = []
        for n in range(cfg.batch_size):
            online_state = target_state = None
            for t in range(cfg.burn_in + cfg.sequence_length):
                if not batch.valid[n, t]:
                    continue
                if online_state is None:  # the first valid step starts from zero
                    online_state, target_state = learner.online.initial_state(1), learner.target.initial_state(1)
                q, online_state = learner.online.step(batch.observations[n, t][None], online_state)
                _, target_state = learner.target.step(batch.observations[n, t][None], target_state)
                if t < cfg.burn_in:
                    continue
                next_online = learner.online.step(batch.next_observations[n, t][None], online_state)[0][0]
                next_target = learner.target.step(batch.next_observations[n, t][None], target_state)[0][0]
                target = batch.rewards[n, t] + batch.discounts[n, t] * next_target[next_online.argmax()]
                errors.append(torch.nn.functional.smooth_l1_loss(q[0, batch.actions[n, t]], target))
        expected = torch.stack(errors).mean().item()
    assert learner.train_step(batch) == pytest.approx(expected, rel=1e-5)


def test_recurrent_loss_falls_on_fixed_sequences() -> None:
    learner = DQNLearner(recurrent_config(learning_rate=1e-3))
    cfg = learner.cfg
    batch = fixed_sequences(cfg.batch_size, cfg.burn_in + cfg.sequence_length, cfg.observation_shape)
    losses = [learner.train_step(batch) for _ in range(100)]
    assert losses[-1] < 0.2 * losses[0]


def test_a_recurrent_learner_stores_linked_episodes_and_learns_from_sequences() -> None:
    learner = DQNLearner(recurrent_config(buffer_size=200, n_step=1))
    shape = learner.cfg.observation_shape
    # Two robots whose episodes interleave step by step, as in a round.
    for step in range(10):
        for robot in (0, 1):
            learner.observe(image(robot * 100 + step, shape), 0, 1.0, image(robot * 100 + step + 1, shape),
                            False, step == 9, robot=robot)
    batch = learner.replay.sample_sequences(64, 5)
    firsts = batch.observations[..., 0, 0, 0].long()
    for row, valid in zip(firsts, batch.valid):
        steps = row[valid]
        assert torch.equal(steps - steps[0], torch.arange(len(steps)))  # consecutive steps of one robot
        assert len(steps) == 5 or steps[0] % 100 == 0  # short only at an episode's first step
    losses = feed_random_steps(learner, 40, start=100)
    assert any(loss is not None for loss in losses)


def test_a_recurrent_learner_resumes_bit_identically(tmp_path: Path) -> None:
    cfg = recurrent_config()
    total_episodes, stop_after = range(10), 5
    reference = run_scripted_episodes(DQNLearner(cfg), total_episodes)
    journal = ReplayJournal(tmp_path / "replay")
    interrupted = DQNLearner(cfg)
    before = run_scripted_episodes(interrupted, range(stop_after), journal)
    save_checkpoint(tmp_path / "checkpoint.pt", interrupted.state_dict(include_replay_storage=False))
    resumed = DQNLearner(cfg)
    resumed.load_state_dict(load_checkpoint(tmp_path / "checkpoint.pt"), journal=ReplayJournal(tmp_path / "replay"))
    after = run_scripted_episodes(resumed, range(stop_after, total_episodes[-1] + 1), journal)
    assert before + after == reference
    assert sum(loss is not None for _, _, loss in reference) > 10


# --- demonstrations (DQfD) --------------------------------------------------------------------
def test_large_margin_loss_hand_case() -> None:
    q_values = torch.tensor([[1.0, 2.0, 0.0], [3.0, 0.0, 0.0], [5.0, 9.0, 5.0]])
    actions = torch.tensor([0, 0, 0])
    # Row 0: max(1 + 0, 2 + 0.8, 0 + 0.8) - 1 = 1.8; row 1: the demonstrated action wins by more than
    # the margin, 0; row 2 is no demonstration and is left out of the mean.
    demonstration = torch.tensor([True, True, False])
    assert float(large_margin_loss(q_values[:1], actions[:1], demonstration[:1], 0.8)) == pytest.approx(1.8)
    assert float(large_margin_loss(q_values, actions, demonstration, 0.8)) == pytest.approx(0.9)
    assert float(large_margin_loss(q_values, actions, torch.zeros(3, dtype=torch.bool), 0.8)) == 0.0


@pytest.mark.parametrize("preset", ["paper", "strong"])
def test_train_step_adds_the_weighted_margin_loss_of_the_demonstrations(preset: str) -> None:
    learner = DQNLearner(small_config(preset, demo_episodes=1, demo_weight=0.5, demo_margin=0.3))
    plain = DQNLearner(small_config(preset))  # the same weights, without demonstrations
    batch = fixed_batch(8, shape=learner.cfg.observation_shape)
    flagged = batch._replace(demonstration=torch.tensor([True, False] * 4))
    with torch.no_grad():
        margin = large_margin_loss(learner.online(batch.observations), batch.actions, flagged.demonstration, 0.3)
    assert float(margin) > 0
    assert learner.train_step(flagged) == pytest.approx(plain.train_step(batch) + 0.5 * float(margin), rel=1e-6)


def test_without_demonstrations_the_flag_changes_nothing() -> None:
    first, second = DQNLearner(small_config("strong")), DQNLearner(small_config("strong"))
    batch = fixed_batch(8, shape=first.cfg.observation_shape)
    assert first.train_step(batch._replace(demonstration=torch.ones(8, dtype=torch.bool))) == second.train_step(batch)
    assert weights_equal(first.online, second.online)
    with pytest.raises(ValueError, match="demo_episodes > 0"):
        first.observe(image(1), 0, 0.0, image(2), False, False, demonstration=True)


def test_demonstrations_stay_in_replay_flagged_and_resume_bit_identically(tmp_path: Path) -> None:
    cfg = small_config("strong", demo_episodes=2)
    demo_steps = sum(episode_plan(episode)[0] for episode in range(2))
    reference = DQNLearner(cfg)
    expected = run_scripted_episodes(reference, range(12), demonstrations=2)
    assert reference.replay.total_added > 2 * cfg.buffer_size  # the ring wrapped over the rest twice
    assert reference.replay.demonstrations == demo_steps
    first_obs = [int(reference.replay.observations[slot].sum()) for slot in range(demo_steps)]
    assert first_obs == [int(random_image((e, s)).sum()) for e in range(2) for s in range(episode_plan(e)[0])]

    journal = ReplayJournal(tmp_path / "replay")
    interrupted = DQNLearner(cfg)
    before = run_scripted_episodes(interrupted, range(7), journal, demonstrations=2)
    save_checkpoint(tmp_path / "checkpoint.pt", interrupted.state_dict(include_replay_storage=False))
    resumed = DQNLearner(cfg)
    resumed.load_state_dict(load_checkpoint(tmp_path / "checkpoint.pt"), journal=ReplayJournal(tmp_path / "replay"))
    assert resumed.replay.demonstrations == demo_steps
    after = run_scripted_episodes(resumed, range(7, 12), journal, demonstrations=2)
    assert before + after == expected
    assert weights_equal(resumed.online, reference.online)


def test_pretraining_takes_its_steps_and_copies_the_target_on_trainings_schedule(
        monkeypatch: pytest.MonkeyPatch) -> None:
    cfg = small_config("strong", demo_episodes=1, demo_pretrain_steps=7, target_update_interval=6, train_frequency=2,
                       learning_starts=1000)
    learner, twin = DQNLearner(cfg), DQNLearner(cfg)
    for each in (learner, twin):
        run_scripted_episodes(each, range(1), demonstrations=1)
    copies: list[int] = []
    sync_target = learner.sync_target
    monkeypatch.setattr(learner, "sync_target", lambda: (copies.append(learner.gradient_steps), sync_target()))
    losses = learner.pretrain()
    assert len(losses) == 7 and learner.gradient_steps == 7 and copies == [3, 6]  # every 6 // 2 steps
    assert all(math.isfinite(loss) for loss in losses)
    assert twin.pretrain() == losses  # deterministic
    assert not weights_equal(twin.online, DQNLearner(cfg).online)
    assert weights_equal(twin.actor, twin.online)  # async_update: acting takes the pre-trained weights


# --- the planner's labels (teacher_labels) --------------------------------------------------------
@pytest.mark.parametrize("preset", ["paper", "strong"])
def test_train_step_adds_the_margin_loss_of_every_labelled_sample(preset: str) -> None:
    teacher = dict(teacher="planner", teacher_labels=True, demo_weight=0.5, demo_margin=0.3)
    learner = DQNLearner(small_config(preset, **teacher))
    plain = DQNLearner(small_config(preset))  # the same weights, without labels
    batch = fixed_batch(8, shape=learner.cfg.observation_shape)
    labels = torch.tensor([4, -1, 0, 2, -1, 1, 3, 0])  # -1: no label, left out of the mean
    with torch.no_grad():
        margin = large_margin_loss(learner.online(batch.observations), labels.clamp(min=0), labels >= 0, 0.3)
    assert float(margin) > 0
    labelled = batch._replace(teacher_actions=labels)
    assert learner.train_step(labelled) == pytest.approx(plain.train_step(batch) + 0.5 * float(margin), rel=1e-6)


def test_labels_go_with_their_step_through_n_step_returns_and_resume(tmp_path: Path) -> None:
    cfg = small_config("strong", teacher="planner", teacher_labels=True)
    learner = DQNLearner(cfg)
    for step in range(6):
        learner.observe(image(step), step % 5, 1.0, image(step + 1), False, False,
                        teacher_action=None if step == 2 else (step + 1) % 5)
    stored = learner.replay.total_added  # n_step 3: the first steps are in replay, the last still pending
    assert stored == 6 - (cfg.n_step - 1)
    assert learner.replay.teacher_actions[:stored].tolist() == [1, 2, -1, 4][:stored]
    save_checkpoint(tmp_path / "checkpoint.pt", learner.state_dict())
    resumed = DQNLearner(cfg)
    resumed.load_state_dict(load_checkpoint(tmp_path / "checkpoint.pt"))
    assert [step.teacher_action for step in resumed.pending] == [0, 1]
    with pytest.raises(ValueError, match="teacher_action 7"):
        learner.observe(image(1), 0, 0.0, image(2), False, False, teacher_action=7)


def test_a_recurrent_learner_adds_the_margin_loss_of_the_labelled_steps_it_learns_from() -> None:
    teacher = dict(teacher="search", teacher_labels=True, demo_weight=0.5, demo_margin=0.3)
    learner = DQNLearner(recurrent_config(**teacher))
    plain = DQNLearner(recurrent_config())  # the same weights, without labels
    cfg = learner.cfg
    steps = cfg.burn_in + cfg.sequence_length
    batch = fixed_sequences(cfg.batch_size, steps, cfg.observation_shape)
    labels = torch.from_numpy(np.random.default_rng(2).integers(-1, 5, (cfg.batch_size, steps)))
    learned = slice(cfg.burn_in, None)  # burn-in steps and padding teach nothing
    with torch.no_grad():
        resets = torch.cat([torch.ones_like(batch.valid[:, :1]), ~batch.valid[:, :-1]], dim=1)
        _, warm = learner.online.unroll(batch.observations[:, :cfg.burn_in], resets[:, :cfg.burn_in])
        q_values, _ = learner.online.unroll(batch.observations[:, learned], resets[:, learned], warm[:, -1])
        kept = labels[:, learned].flatten()
        margin = large_margin_loss(q_values.flatten(0, 1), kept.clamp(min=0),
                                   (kept >= 0) & batch.valid[:, learned].flatten(), 0.3)
    assert float(margin) > 0
    labelled = batch._replace(teacher_actions=labels)
    assert learner.train_step(labelled) == pytest.approx(plain.train_step(batch) + 0.5 * float(margin), rel=1e-5)


def test_a_recurrent_learner_samples_its_labels_with_their_sequences() -> None:
    learner = DQNLearner(recurrent_config(buffer_size=200, n_step=1, teacher="search", teacher_labels=True))
    shape = learner.cfg.observation_shape
    for step in range(10):
        learner.observe(image(step, shape), 0, 1.0, image(step + 1, shape), False, step == 9,
                        teacher_action=step % 5)
    batch = learner.replay.sample_sequences(16, 4)
    assert batch.teacher_actions is not None
    firsts = batch.observations[..., 0, 0, 0].long()
    assert torch.equal(batch.teacher_actions[batch.valid], firsts[batch.valid] % 5)  # each label with its step


def test_without_teacher_labels_a_label_is_not_kept() -> None:
    learner = DQNLearner(small_config("strong"))
    learner.observe(image(1), 0, 0.0, image(2), True, False, teacher_action=3)
    assert learner.replay.teacher_actions.size == 0 and learner.replay.sample(2).teacher_actions is None
