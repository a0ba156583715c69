"""Rounds of episodes over N robots: episodes under way, their transitions and frame stacks, and who
chooses each action (the learner, the baseline controller or the planner teacher; pure, no ROS).

A round only needs envs with the Gymnasium API plus ``step_async`` / ``step_wait``; it runs the
same on ``DirectEnv`` (in-process) and ``RosEnv`` (over the simulator's topics).
"""

from __future__ import annotations

import math
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np

from sar_agent.checkpoint import generator_state, set_generator_state
from sar_agent.dqn import DQNConfig, DQNLearner, epsilon_at
from sar_agent.dqn.learner_process import LearnerLost
from sar_agent.env_contract import RescueEnv
from sar_agent.envs import SimulatorLost
from sar_agent.run.config import BASELINE, EVAL, RANDOM, TRAIN, RunConfig
from sar_agent.run.hooks import RunHooks
from sar_agent.run.records import EpisodeRecord, StepRecord
from sar_agent.task import stalled, victim_targets
from sar_agent.teaching import Teachers
from sar_sim.arena import PAPER_LAYOUT


class FrameStack:
    """The last k camera frames along channels; an episode starts with k copies of its first frame."""

    def __init__(self, k: int) -> None:
        self._frames: deque[np.ndarray] = deque(maxlen=k)

    def reset(self, frame: np.ndarray) -> np.ndarray:
        self._frames.clear()
        self._frames.extend([frame] * self._frames.maxlen)
        return self.observation()

    def push(self, frame: np.ndarray) -> np.ndarray:
        self._frames.append(frame)
        return self.observation()

    def observation(self) -> np.ndarray:
        return self._frames[0] if self._frames.maxlen == 1 else np.concatenate(self._frames, axis=2)

    def latest(self) -> np.ndarray:
        """The newest frame alone (what the baseline controller sees)."""
        return self._frames[-1]


class _Transition(NamedTuple):
    """One step, kept until it is stored (during the next step's simulation)."""

    obs: np.ndarray
    action: int
    reward: float
    next_obs: np.ndarray
    terminated: bool
    truncated: bool
    record: StepRecord
    stalled: bool  # the robot neither moved nor turned (task.stalled)
    robot: int
    aux_target: tuple[float, ...] | None  # task.victim_targets at obs, when the learner predicts them
    demonstration: bool  # the teacher chose the action (DQNConfig.demo_episodes)
    teacher_action: int  # the planner's label for obs (DQNConfig.teacher_labels); -1: none


class RobotLost(Exception):
    """One robot's world was lost inside a round (the round runs again without it)."""

    def __init__(self, robot: int, error: SimulatorLost, begun: list[tuple[int, int]]) -> None:
        super().__init__(f"robot {robot}: {error}")
        self.robot, self.error, self.begun = robot, error, begun  # begun: (episode, robot) in the round


class LearnerLostInRound(Exception):
    """The learner process was lost inside a round (the round runs again with a new one)."""

    def __init__(self, error: LearnerLost, begun: list[tuple[int, int]]) -> None:
        super().__init__(str(error))
        self.error, self.begun = error, begun  # begun: (episode, robot) in the round


@dataclass
class _Episode:
    """One robot's episode under way."""

    robot: int
    episode: int
    mode: str
    epsilon: float
    arena_seed: int
    options: dict[str, Any]
    frames: FrameStack
    obs: np.ndarray
    action: int
    q_values: list[float]
    distance: float
    pose: Any
    victim: Any  # the victim's position at obs, when the env reports it
    started: float  # perf_counter s, after the reset
    steps: int = 0
    episode_return: float = 0.0
    success: bool = False
    losses: list[float] = field(default_factory=list)
    unfinished: _Transition | None = None  # the previous step, stored while the next one runs
    demonstration: bool = False  # a training episode the teacher drives (DQNConfig.demo_episodes)
    teacher_action: int = -1  # the planner's label for obs (teacher_labels, teacher_mix); -1: none


class RoundCollector:
    """Runs rounds of episodes on the run's robots and makes their records: the episodes' resets,
    steps, transitions (into replay when training, with the learner's updates) and step hooks."""

    def __init__(self, envs: list[RescueEnv], run: RunConfig, dqn: DQNConfig, hooks: RunHooks,
                 learner: DQNLearner | None) -> None:
        self.envs, self.run, self.dqn, self.hooks = envs, run, dqn, hooks
        self.learner = learner  # eval: replaced by the weights to evaluate (Runner.prepare)
        # baseline mode, and training's teachers (demonstrations, the planner's labels), one per robot.
        self.teachers = Teachers(len(envs), run.mode == BASELINE, run.mode == TRAIN, dqn)
        self._random_actions = np.random.default_rng(np.random.SeedSequence([run.seed, 7]))

    def generators(self) -> dict[str, Any]:
        """The random generators an episode draws from outside training (acting, random actions)."""
        states = {"random": generator_state(self._random_actions)}
        if self.learner is not None:
            states["act"] = generator_state(self.learner.act_rng)
        return states

    def set_generators(self, states: dict[str, Any]) -> None:
        set_generator_state(self._random_actions, states["random"])
        if self.learner is not None and "act" in states:
            set_generator_state(self.learner.act_rng, states["act"])

    def _epsilon(self, episode: int) -> float:
        if self.run.mode == TRAIN:
            return epsilon_at(episode, self.dqn)
        return {RANDOM: 1.0, BASELINE: 0.0}.get(self.run.mode, self.run.eval_epsilon)

    def _stamp(self, robot: int) -> int:
        """Sim time of the env's latest observation (an env attribute: info must not depend on history)."""
        return int(self.envs[robot].stamp_ns)

    def _choose_actions(self, runs: list[_Episode]) -> None:
        """The next action of each episode under way, in robot order: the baseline controller's (baseline
        mode, its demonstrations), the planner's (its demonstrations, the steps teacher_mix gives it),
        else one forward pass for all of them (``DQNLearner.act_batch``), each robot drawing as if it
        acted alone. The planner labels every training step it can (teacher_labels)."""
        learned = []
        for run in runs:
            run.teacher_action = self.teachers.planner_label(run.robot, run.mode == TRAIN, run.pose,
                                                             run.frames.latest())
            if run.mode == BASELINE or (run.demonstration and self.teachers.baseline_drives):
                run.action, run.q_values = self.teachers.seeker_action(run.robot, run.frames.latest()), []
            elif run.teacher_action >= 0 and (run.demonstration
                                              or self.teachers.planner_takes(run.episode, run.steps)):
                run.action, run.q_values = run.teacher_action, []
            elif self.learner is None:
                run.action, run.q_values = int(self._random_actions.integers(self.envs[0].action_space.n)), []
            else:
                learned.append(run)
        for run in runs:  # what replay keeps (the planner may still have taken the step)
            run.teacher_action = self.teachers.stored_label(run.teacher_action, run.frames.latest())
        if not learned:
            return
        chosen = self.learner.act_batch([run.obs for run in learned], [run.epsilon for run in learned],
                                        [run.robot for run in learned], [run.steps == 0 for run in learned])
        for run, (action, q_values) in zip(learned, chosen):
            run.action, run.q_values = action, [float(q) for q in q_values]

    # --- a round: robots step together ------------------------------------------------------
    def run_round(self, episodes: range, robots: list[int], mode: str, arena_seed: int, step_limit: int,
                  part: int | None) -> list[EpisodeRecord]:
        """The round's episodes on ``robots``, handed out in order (the lowest robot first) as robots
        become free. Each tick all robots under way step together: one forward pass chooses every
        robot's action, every command goes out, then the previous steps are stored and learned from
        (one update check per env step), then every observation comes in, in robot order (a robot
        whose episode ended starts its next one). The order depends on episode lengths alone, so a
        run is the same whatever the timing; with one robot it is one episode, exactly as always."""
        training = mode == TRAIN
        queue, active = deque(episodes), {}
        begun: list[tuple[int, int]] = []
        finished: list[EpisodeRecord] = []
        robot = robots[0]
        try:
            for robot in robots:
                if queue:
                    begun.append((queue[0], robot))
                    active[robot] = self._begin_episode(robot, queue.popleft(), mode, arena_seed, step_limit)
            while active:
                ticking = sorted(active)
                self._choose_actions([active[robot] for robot in ticking])
                for robot in ticking:
                    self.envs[robot].step_async(active[robot].action)
                for robot in ticking:
                    self._learn_while_stepping(active[robot], training)
                for robot in ticking:
                    if not self._step_episode(active[robot], training):
                        continue
                    finished.append(self._end_episode(active.pop(robot), training, part))
                    self.hooks.on_episode_done(finished[-1])
                    if queue:
                        begun.append((queue[0], robot))
                        active[robot] = self._begin_episode(robot, queue.popleft(), mode, arena_seed, step_limit)
            if training:  # the learner's state, for the round's checkpoint, fetched while a loss can rerun the round
                self.learner.background.pull_state()
        except SimulatorLost as error:
            raise RobotLost(robot, error, begun) from error
        except LearnerLost as error:
            raise LearnerLostInRound(error, begun) from error
        return sorted(finished, key=lambda record: record.episode)

    def _begin_episode(self, robot: int, episode: int, mode: str, arena_seed: int, step_limit: int) -> _Episode:
        training = mode == TRAIN
        demonstration = training and episode < self.dqn.demo_episodes
        # Validation is greedy, and a demonstration draws nothing.
        epsilon = self._epsilon(episode) if mode == self.run.mode and not demonstration else 0.0
        evaluating = mode in (EVAL, RANDOM, BASELINE)
        options = {"arena_seed": arena_seed, "arena_index": episode, "max_steps": step_limit,
                   # Training and validation episodes are laid out as the learner's preset says; the
                   # others as the run says ('' : the paper's).
                   "layout": self.run.layout if evaluating else self.learner.cfg.layout,
                   # Training episodes are randomized as the learner's preset says; the others as the
                   # simulator itself is set up ('' : nominal unless its randomize.* say otherwise).
                   "randomization": self.learner.cfg.randomization if training else "",
                   "shift": self.run.shift if evaluating else ""}
        self.hooks.on_episode_start(mode, episode, robot)  # first, so a recorder sees the reset too
        obs, info = self.envs[robot].reset(options=options)
        self.teachers.begin(robot, training, demonstration, (arena_seed, episode, options["layout"]),
                            info.get("victim"))
        frames = FrameStack(self.learner.cfg.frame_stack if self.learner else 1)
        obs = frames.reset(obs)
        # The first action comes with the other robots' (_choose_actions).
        return _Episode(robot, episode, mode, epsilon, arena_seed, options, frames, obs, -1, [],
                        float(info.get("distance", math.nan)), info.get("pose"), info.get("victim"),
                        time.perf_counter(), demonstration=demonstration)

    def _learn_while_stepping(self, run: _Episode, training: bool) -> None:
        """While the simulator (another process, under ROS) moves the robot: store the previous
        step and learn. Same order of replay writes, updates and RNG draws as storing it before
        acting, so results do not depend on it; only the waiting overlaps."""
        if run.unfinished is not None:
            self._finish(run.unfinished, training)
            run.unfinished = None
        loss = self.learner.train_step_if_due() if training else None
        if loss is not None:
            run.losses.append(loss)
            self.hooks.on_updates(self.learner)

    def _step_episode(self, run: _Episode, training: bool) -> bool:
        """Takes the robot's observation; True if its episode ended with it (else its next action is
        still to be chosen)."""
        next_obs, reward, terminated, truncated, info = self.envs[run.robot].step_wait()
        next_obs = run.frames.push(next_obs)
        run.steps += 1
        run.episode_return += reward
        run.distance = float(info.get("distance", math.nan))
        next_pose = info.get("pose")
        transition = _Transition(run.obs, run.action, float(reward), next_obs, terminated, truncated,
                                 StepRecord(run.mode, run.episode, run.steps, run.action, float(reward), run.epsilon,
                                            run.q_values, run.distance, self._stamp(run.robot), run.robot),
                                 run.pose is not None and next_pose is not None and stalled(run.pose, next_pose),
                                 run.robot, self._aux_target(run), run.demonstration, run.teacher_action)
        run.pose, run.victim = next_pose, info.get("victim")
        if terminated or truncated:
            self._finish(transition, training)
            run.success = bool(terminated)
            return True
        run.obs = next_obs
        run.unfinished = transition
        return False

    def _aux_target(self, run: _Episode) -> tuple[float, ...] | None:
        """Where the victim was at the step's observation, for a learner with an auxiliary head."""
        if self.learner is None or not self.learner.aux_size:
            return None
        return victim_targets(run.pose, run.victim)

    def _end_episode(self, run: _Episode, training: bool, part: int | None) -> EpisodeRecord:
        if training:  # a background update (async_update) lands inside its episode, before the checkpoint
            last_loss = self.learner.settle()
            if last_loss is not None:
                run.losses.append(last_loss)
                self.hooks.on_updates(self.learner)
        wall = time.perf_counter() - run.started
        return EpisodeRecord(run.mode, run.episode // self.run.episodes_per_part if part is None else part,
                             run.episode, run.steps, run.success, float(run.episode_return), run.epsilon,
                             float(np.mean(run.losses)) if run.losses else math.nan, run.arena_seed, run.episode,
                             run.steps / wall if wall > 0 else 0.0, wall, run.distance, run.options["shift"],
                             run.robot, run.options["layout"] or PAPER_LAYOUT)

    def _finish(self, transition: _Transition, training: bool) -> None:
        """Replay (when training) and the step hooks (live state, recorder) for one finished step."""
        if training:
            self.learner.observe(transition.obs, transition.action, transition.reward, transition.next_obs,
                                 transition.terminated, transition.truncated, transition.stalled, transition.robot,
                                 transition.aux_target, transition.demonstration,
                                 transition.teacher_action if transition.teacher_action >= 0 else None)
        self.hooks.on_step(transition.record)
