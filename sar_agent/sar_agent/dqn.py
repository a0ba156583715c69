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

from __future__ import annotations

import copy
import dataclasses
import math
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any, Literal, NamedTuple

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from sar_agent.checkpoint import generator_state, set_generator_state
from sar_agent.replay import ReplayBatch, ReplayBuffer, ReplayJournal, SequenceBatch
from sar_agent.task import AUX_TARGET_NAMES
from sar_sim.arena import LAYOUTS
from sar_sim.randomization import RANDOMIZATIONS

STATE_FORMAT_VERSION = 1

# QNetwork's valid convolutions (5/2, 3/2, 3/1) need at least 17 pixels per side.
MIN_IMAGE_SIDE = 17
# The TD losses DQNConfig.loss names.
TD_LOSSES: Mapping[str, Callable[..., torch.Tensor]] = MappingProxyType({"huber": F.smooth_l1_loss, "mse": F.mse_loss})
# The encoders QNetwork can take, and the smallest image side each one's valid convolutions allow.
ENCODERS: Mapping[str, int] = MappingProxyType({"small": MIN_IMAGE_SIDE, "nature": 36})
# Who may teach (DQNConfig.teacher): the camera-only controller, or the planner over the true map.
BASELINE_TEACHER, PLANNER_TEACHER = "baseline", "planner"
TEACHERS = (BASELINE_TEACHER, PLANNER_TEACHER)


@dataclass(frozen=True, kw_only=True)
class DQNConfig:
    """All learner hyperparameters; counts are env steps unless named otherwise.

    Every field added after the first release has a default that keeps the earlier behaviour,
    so checkpoints that predate it still resume (see DQNLearner._check_compatible).
    """

    preset: str
    image_shape: tuple[int, int, int] = (39, 52, 3)  # H, W, C of the uint8 camera image
    # Camera frames the network sees at once, stacked along channels (1 = the paper's single frame).
    # Two frames show whether the robot moves at all: a single frame of a wall looks the same
    # whether the robot drives along it or is stuck against it.
    frame_stack: int = 1
    num_actions: int = 5
    gamma: float = 0.99
    learning_rate: float
    adam_eps: float
    batch_size: int = 32
    buffer_size: int = 50_000
    learning_starts: int = 1000  # env steps before any gradient update
    # One gradient step every 4 env steps, as Mnih et al.: a gradient step costs several
    # simulator steps on one core, and the protocol must fit in half an hour through ROS.
    train_frequency: int = 4  # env steps per gradient step
    target_update_interval: int = 1000  # env steps between hard target copies
    double_q: bool
    dueling: bool
    n_step: int
    loss: Literal["mse", "huber"]
    max_grad_norm: float | None
    reward_scale: float = 1.0  # rewards are multiplied by this before being stored
    # A cost per step, in the task's reward units, that the learner subtracts from every reward
    # before scaling (the env's reward, logs and live state stay the paper's eq. 3). Habitat's
    # PointNav reward (Savva et al. 2019) adds such a slack to the same distance-progress reward.
    # Why: with the progress reward alone a greedy loop (stuck against a box, turning in place) is
    # worth 0, and a detour round a box can be worth less than that within a 0.9 horizon; with a
    # cost the loop is worth -step_cost / (1 - gamma) and any way on beats it. 0 = off (the paper).
    step_cost: float = 0.0
    # A cost, in the task's reward units, subtracted (like step_cost) only from the steps after which
    # the robot neither moved nor turned (task.stalled, from the poses in odom). Why: most greedy
    # failures are one action pushing against a box, often one outside the camera's view, and the
    # progress reward makes that loop worth 0, about what a detour is worth within a 0.9 horizon;
    # with the cost the loop is worth -stall_penalty / (1 - gamma) and the TD targets of the rare
    # stuck states stand out. The env's reward, logs and live state stay eq. 3. 0 = off (the paper).
    stall_penalty: float = 0.0
    epsilon_start: float = 1.0
    epsilon_end: float = 0.1
    episodes_per_part: int = 50
    epsilon_decay_episodes: int = 25
    torch_threads: int = 1
    # Run each gradient step in a worker thread while the agent keeps acting (and the simulator
    # keeps stepping) with the weights of the update before: the policy lags by one update (at most
    # train_frequency env steps). Updates, batches and their order are those of a synchronous run,
    # so a run stays deterministic and resumable; only the actions see weights one update older.
    async_update: bool = False
    # Random-shift augmentation of the sampled minibatch (DrQ, Kostrikov et al. 2020; Yarats et al.
    # 2021): each observation and next observation is edge-padded by this many pixels per side and
    # cropped back at a random offset, the same offset for all stacked frames of one sample. It
    # regularises a small pixel-based Q-network towards what a shift of a few pixels cannot
    # change. Acting always sees the raw image. 0 = off (the paper).
    augment_shift: int = 0
    # Model selection on held-out validation arenas (disjoint from training and evaluation): at the
    # end of each part from validation_from_part (1-based) on, the greedy policy drives
    # validation_episodes arenas and the best weights so far are kept as best.pt. Validation takes
    # no random draw, replay write or update, so training follows exactly the run it would without.
    # Why: greedy success of end-of-run weights varies far more than training curves show
    # (docs/results.md), so the last weights are a noisy pick among similar candidates.
    validation_episodes: int = 0  # 0: no validation (the paper's protocol)
    validation_from_part: int = 1
    # What the simulator randomizes in this learner's training episodes: a name of
    # sar_sim.randomization.RANDOMIZATIONS, set on the simulator at each reset ('' = whatever the
    # simulator is set up with: nothing by default). Not seen by the network; kept here so a
    # checkpoint says what it was trained on and a resumed run keeps it.
    randomization: str = ""
    # Where the simulator puts the victim and the robot in this learner's training and validation
    # episodes: a name of sar_sim.arena.LAYOUTS ('' = the paper's corners). Like randomization, not
    # seen by the network: kept so a checkpoint says what it was trained on.
    layout: str = ""
    # Weight of an auxiliary loss (0 = off): a third head on the encoder predicts, from the image
    # alone, where the victim is (task.victim_targets: bearing, distance, in the view cone) from the
    # simulator's ground truth, and its loss is added to the TD loss with this weight. Why: Mirowski
    # et al. 2017 found such prediction tasks speed up and improve camera-only navigation; the TD
    # loss alone gives the encoder a weak, noisy signal of where the victim is. Training only: acting
    # uses the Q-values, so a policy trained with it still drives from the camera alone.
    aux_weight: float = 0.0
    # The convolutional encoder: "small" (the paper's "simpler than Mnih's" CNN, 16/32/32 channels
    # and a 128-unit head) or "nature" (Mnih et al. 2015's 32/64/64 channels with 8/4/3 kernels and
    # a 512-unit layer: the NatureCNN of Stable-Baselines3's CnnPolicy; images of 36 px or more).
    # Why: SB3's DQN with this encoder matched `strong` without any of its other changes.
    encoder: str = "small"
    # A recurrent Q-network (DRQN, Hausknecht & Stone 2015; R2D2's burn-in, Kapturowski et al. 2019):
    # this many GRU units between the encoder and the heads (0 = none, the feed-forward net). Why:
    # most greedy failures are loops in which the last frame or two cannot tell "stuck" from
    # "moving" (docs/results.md, "How do greedy episodes end?"); a memory of the episode can. The
    # state starts at zero with each episode, on the robot as in replay, so a checkpoint (written
    # between episodes) needs none. With it, batch_size counts sequences of sequence_length steps,
    # each preceded by up to burn_in steps that only warm the state up.
    memory_size: int = 0
    sequence_length: int = 8
    burn_in: int = 4
    # Demonstrations from the baseline controller (DQfD, Hester et al. 2018): the first demo_episodes
    # training episodes are driven by sar_agent.baseline.VictimSeeker instead of epsilon-greedy, and
    # their transitions stay in replay for good, flagged. Why: epsilon-greedy rarely reaches the
    # victim in the first episodes of a run, so early replay holds few successes to learn from; the
    # controller reaches it from the camera alone. 0 = off (the paper).
    demo_episodes: int = 0
    # The large margin l(a_E, a) of DQfD's supervised loss J_E = max_a [Q(s,a) + l(a_E,a)] - Q(s,a_E)
    # (0 for the demonstrated action a_E): the demonstrated action must beat the others by this much,
    # or the loss pushes it up. Why: TD alone ranks actions the demonstrations never took arbitrarily,
    # and greedy acting would pick them. Hester et al.'s 0.8.
    demo_margin: float = 0.8
    # lambda of J_E: it is averaged over the demonstration samples of each batch (0 when a batch holds
    # none) and added to the TD loss with this weight; Hester et al.'s 1.0.
    demo_weight: float = 1.0
    # Gradient steps on replay (then only demonstrations) right after the last demonstration episode,
    # before the learner acts: DQfD's pre-training, so the first greedy episodes start from a policy
    # that imitates the controller instead of from random weights. The target net is copied every
    # target_update_interval // train_frequency of them, the ratio of updates to copies of training.
    demo_pretrain_steps: int = 0
    # Who teaches: ``baseline`` (the camera-only controller, sar_agent.baseline) or ``planner`` (a
    # shortest-path planner over the true map, sar_agent.planner: it reads the arena, the robot's
    # pose and the victim's, so it can teach in simulation only). It drives the demo_episodes and,
    # the planner only, labels and mixes below.
    teacher: str = "baseline"
    # DAgger (Ross et al. 2011) inside DQN: the planner labels every training step with the action it
    # would take from the robot's pose there, and the large margin loss (demo_margin, demo_weight)
    # pulls the labelled action up in every labelled sample. Why: demonstrations alone cover only the
    # teacher's own states; a student that strays learns nothing about getting back, while labels on
    # the student's own states do teach it (the teacher knows the way from anywhere).
    teacher_labels: bool = False
    # The chance that a training step takes the planner's action instead of the student's
    # (epsilon-greedy) one, falling linearly to 0 at episode teacher_mix_episodes: DAgger's beta,
    # so early episodes reach the victim and replay holds the way there from the start.
    teacher_mix: float = 0.0
    teacher_mix_episodes: int = 0
    seed: int = 0

    def __post_init__(self) -> None:
        problems = _config_problems(self)
        if problems:
            raise ValueError("invalid DQNConfig: " + "; ".join(problems))

    @property
    def observation_shape(self) -> tuple[int, int, int]:
        """What the network and the replay buffer hold: frame_stack frames along channels."""
        height, width, channels = self.image_shape
        return height, width, channels * self.frame_stack

    def describe(self) -> str:
        """One ``name = value`` line per field, for the start-of-run log."""
        return "\n".join(f"{f.name} = {getattr(self, f.name)!r}" for f in dataclasses.fields(self))

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def _config_problems(cfg: DQNConfig) -> list[str]:
    """Human-readable reasons why ``cfg`` is nonsense (empty list if it is fine)."""
    problems: list[str] = []

    def check(ok: bool, message: str) -> None:
        if not ok:
            problems.append(message)

    check(isinstance(cfg.preset, str) and cfg.preset != "", f"preset must be a non-empty string, got {cfg.preset!r}")
    check(isinstance(cfg.frame_stack, int) and 1 <= cfg.frame_stack <= 8,
          f"frame_stack must be an int in [1, 8], got {cfg.frame_stack!r}")
    shape = cfg.image_shape
    check(
        isinstance(shape, tuple) and len(shape) == 3 and all(isinstance(s, int) for s in shape),
        f"image_shape must be a tuple (H, W, C) of ints, got {shape!r}",
    )
    if not problems:
        height, width, channels = shape
        side = ENCODERS.get(cfg.encoder, MIN_IMAGE_SIDE)
        check(
            min(height, width) >= side and channels >= 1,
            f"image_shape {shape} too small: QNetwork's {cfg.encoder} encoder needs H, W >= {side} and C >= 1",
        )
    check(cfg.num_actions >= 1, f"num_actions must be >= 1, got {cfg.num_actions}")
    check(0.0 <= cfg.gamma <= 1.0, f"gamma must be in [0, 1], got {cfg.gamma}")
    check(cfg.learning_rate > 0, f"learning_rate must be > 0, got {cfg.learning_rate}")
    check(cfg.adam_eps > 0, f"adam_eps must be > 0, got {cfg.adam_eps}")
    check(cfg.batch_size >= 1, f"batch_size must be >= 1, got {cfg.batch_size}")
    check(cfg.buffer_size >= cfg.batch_size,
          f"buffer_size ({cfg.buffer_size}) must be >= batch_size ({cfg.batch_size})")
    check(cfg.learning_starts >= 0, f"learning_starts must be >= 0, got {cfg.learning_starts}")
    check(cfg.train_frequency >= 1, f"train_frequency must be >= 1, got {cfg.train_frequency}")
    check(cfg.target_update_interval >= 1, f"target_update_interval must be >= 1, got {cfg.target_update_interval}")
    check(isinstance(cfg.double_q, bool), f"double_q must be a bool, got {cfg.double_q!r}")
    check(isinstance(cfg.dueling, bool), f"dueling must be a bool, got {cfg.dueling!r}")
    check(isinstance(cfg.n_step, int) and cfg.n_step >= 1, f"n_step must be an int >= 1, got {cfg.n_step!r}")
    check(cfg.loss in TD_LOSSES, f"loss must be one of {sorted(TD_LOSSES)}, got {cfg.loss!r}")
    check(
        cfg.max_grad_norm is None or cfg.max_grad_norm > 0,
        f"max_grad_norm must be None or > 0, got {cfg.max_grad_norm}",
    )
    check(
        math.isfinite(cfg.reward_scale) and cfg.reward_scale > 0,
        f"reward_scale must be finite and > 0, got {cfg.reward_scale}",
    )
    check(math.isfinite(cfg.step_cost) and cfg.step_cost >= 0,
          f"step_cost must be finite and >= 0, got {cfg.step_cost}")
    check(math.isfinite(cfg.stall_penalty) and cfg.stall_penalty >= 0,
          f"stall_penalty must be finite and >= 0, got {cfg.stall_penalty}")
    check(0.0 <= cfg.epsilon_start <= 1.0, f"epsilon_start must be in [0, 1], got {cfg.epsilon_start}")
    check(0.0 <= cfg.epsilon_end <= 1.0, f"epsilon_end must be in [0, 1], got {cfg.epsilon_end}")
    check(cfg.episodes_per_part >= 1, f"episodes_per_part must be >= 1, got {cfg.episodes_per_part}")
    check(
        0 <= cfg.epsilon_decay_episodes <= cfg.episodes_per_part,
        f"epsilon_decay_episodes must be in [0, episodes_per_part={cfg.episodes_per_part}], "
        f"got {cfg.epsilon_decay_episodes}",
    )
    check(isinstance(cfg.validation_episodes, int) and cfg.validation_episodes >= 0,
          f"validation_episodes must be an int >= 0, got {cfg.validation_episodes!r}")
    check(isinstance(cfg.validation_from_part, int) and cfg.validation_from_part >= 1,
          f"validation_from_part must be an int >= 1, got {cfg.validation_from_part!r}")
    check(isinstance(cfg.augment_shift, int) and 0 <= cfg.augment_shift <= MIN_IMAGE_SIDE // 2,
          f"augment_shift must be an int in [0, {MIN_IMAGE_SIDE // 2}], got {cfg.augment_shift!r}")
    check(cfg.torch_threads >= 1, f"torch_threads must be >= 1, got {cfg.torch_threads}")
    check(cfg.randomization == "" or cfg.randomization in RANDOMIZATIONS,
          f"randomization must be '' or one of {', '.join(RANDOMIZATIONS)}, got {cfg.randomization!r}")
    check(cfg.layout == "" or cfg.layout in LAYOUTS,
          f"layout must be '' or one of {', '.join(LAYOUTS)}, got {cfg.layout!r}")
    check(math.isfinite(cfg.aux_weight) and cfg.aux_weight >= 0,
          f"aux_weight must be finite and >= 0, got {cfg.aux_weight}")
    check(cfg.encoder in ENCODERS, f"encoder must be one of {', '.join(ENCODERS)}, got {cfg.encoder!r}")
    check(isinstance(cfg.memory_size, int) and cfg.memory_size >= 0,
          f"memory_size must be an int >= 0, got {cfg.memory_size!r}")
    check(isinstance(cfg.sequence_length, int) and cfg.sequence_length >= 1,
          f"sequence_length must be an int >= 1, got {cfg.sequence_length!r}")
    check(isinstance(cfg.burn_in, int) and cfg.burn_in >= 0, f"burn_in must be an int >= 0, got {cfg.burn_in!r}")
    check(isinstance(cfg.demo_episodes, int) and cfg.demo_episodes >= 0,
          f"demo_episodes must be an int >= 0, got {cfg.demo_episodes!r}")
    check(math.isfinite(cfg.demo_margin) and cfg.demo_margin >= 0,
          f"demo_margin must be finite and >= 0, got {cfg.demo_margin}")
    check(math.isfinite(cfg.demo_weight) and cfg.demo_weight >= 0,
          f"demo_weight must be finite and >= 0, got {cfg.demo_weight}")
    check(isinstance(cfg.demo_pretrain_steps, int) and cfg.demo_pretrain_steps >= 0,
          f"demo_pretrain_steps must be an int >= 0, got {cfg.demo_pretrain_steps!r}")
    check(cfg.demo_pretrain_steps == 0 or cfg.demo_episodes > 0,
          "demo_pretrain_steps must be 0 without demonstrations (demo_episodes = 0): there is nothing to pre-train on")
    check(cfg.teacher in TEACHERS, f"teacher must be one of {', '.join(TEACHERS)}, got {cfg.teacher!r}")
    check(isinstance(cfg.teacher_labels, bool), f"teacher_labels must be a bool, got {cfg.teacher_labels!r}")
    check(math.isfinite(cfg.teacher_mix) and 0.0 <= cfg.teacher_mix <= 1.0,
          f"teacher_mix must be in [0, 1], got {cfg.teacher_mix}")
    check(isinstance(cfg.teacher_mix_episodes, int) and cfg.teacher_mix_episodes >= 0,
          f"teacher_mix_episodes must be an int >= 0, got {cfg.teacher_mix_episodes!r}")
    check((cfg.teacher_mix > 0) == (cfg.teacher_mix_episodes > 0),
          "teacher_mix and teacher_mix_episodes must be both 0 or both > 0")
    if cfg.teacher_labels or cfg.teacher_mix:
        check(cfg.teacher == PLANNER_TEACHER, "teacher_labels and teacher_mix need teacher 'planner' (the baseline "
              "acts on its own episode's frames, so it cannot label another policy's steps)")
    if cfg.memory_size:  # what the recurrent path does not implement
        check(cfg.aux_weight == 0, "aux_weight must be 0 with memory_size > 0 (no auxiliary head on a recurrent net)")
        check(cfg.augment_shift == 0, "augment_shift must be 0 with memory_size > 0 (no shifts of sequences)")
        check(cfg.demo_episodes == 0,
              "demo_episodes must be 0 with memory_size > 0 (sequences do not skip the demonstrations' slots)")
        check(not cfg.teacher_labels, "teacher_labels must be false with memory_size > 0 (no labels in sequences)")
    check(isinstance(cfg.seed, int) and cfg.seed >= 0, f"seed must be an int >= 0, got {cfg.seed!r}")
    return problems


def saved_config(saved: dict[str, Any]) -> DQNConfig:
    """The config a checkpoint recorded, whatever its preset is called today.

    Every field is rebuilt from the checkpoint, never from the preset table: a preset may be renamed
    or redefined, or become an experiment. A field missing from an older checkpoint predates that
    field, and at its default it changes nothing.
    """
    return config_from_fields(saved, "in the checkpoint (this version does not know them)")


def config_from_fields(fields: dict[str, Any], where: str) -> DQNConfig:
    """A DQNConfig from a field dict (a missing field takes its default), refusing names it lacks."""
    names = {f.name for f in dataclasses.fields(DQNConfig)}
    unknown = sorted(set(fields) - names)
    if unknown:
        raise ValueError(f"unknown DQNConfig field(s) {unknown} {where}; valid fields: {sorted(names - {'preset'})}")
    if "image_shape" in fields:  # a list from YAML/JSON/argparse or a checkpoint
        fields = {**fields, "image_shape": tuple(fields["image_shape"])}
    return DQNConfig(**fields)


def epsilon_at(episode: int, cfg: DQNConfig) -> float:
    """Exploration rate for a whole episode (global 0-based index).

    Each part of ``episodes_per_part`` episodes restarts at epsilon_start and decays
    linearly to epsilon_end at its episode ``epsilon_decay_episodes``, then stays there.
    """
    if episode < 0:
        raise ValueError(f"episode must be >= 0, got {episode}")
    episode_in_part = episode % cfg.episodes_per_part
    if episode_in_part >= cfg.epsilon_decay_episodes:
        return cfg.epsilon_end
    fraction = episode_in_part / cfg.epsilon_decay_episodes
    return cfg.epsilon_start + fraction * (cfg.epsilon_end - cfg.epsilon_start)


class QNetwork(nn.Module):
    """A CNN encoder (``small``: "simpler than Mnih's"; ``nature``) and Q heads: uint8 N,H,W,C images
    -> N,A Q-values. With ``memory_size`` a GRU cell sits between them and the net steps through
    time (``step``, ``unroll``) instead of taking one image at a time (``forward``)."""

    def __init__(self, image_shape: tuple[int, int, int], num_actions: int, dueling: bool,
                 aux_outputs: int = 0, encoder: str = "small", memory_size: int = 0) -> None:
        super().__init__()
        height, width, channels = image_shape
        self.image_shape = image_shape
        self.dueling = dueling
        self.features = _encoder(encoder, channels, image_shape)
        with torch.no_grad():
            flat_size = self.features(torch.zeros(1, channels, height, width)).shape[1]
        head_size = memory_size or flat_size
        if dueling:
            self.value_head = _mlp_head(head_size, 1)
            self.advantage_head = _mlp_head(head_size, num_actions)
        else:
            self.q_head = _mlp_head(head_size, num_actions)
        # Created last, so the Q-network's initial weights do not depend on whether they exist.
        self.aux_head = _mlp_head(flat_size, aux_outputs) if aux_outputs else None
        self.memory = nn.GRUCell(flat_size, memory_size) if memory_size else None

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        if self.memory is not None:
            raise RuntimeError("a recurrent QNetwork steps through time: use step() or unroll()")
        return self._q_values(self._features(images))

    def initial_state(self, count: int) -> torch.Tensor:
        """The zero state every episode starts from (count, memory_size)."""
        assert self.memory is not None
        return torch.zeros(count, self.memory.hidden_size)

    def step(self, images: torch.Tensor, state: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """One time step: N,H,W,C images and N,M states -> N,A Q-values and the N,M states after them."""
        assert self.memory is not None
        state = self.memory(self._features(images), state)
        return self._q_values(state), state

    def unroll(self, images: torch.Tensor, resets: torch.Tensor,
               state: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """N,T,H,W,C images in time order -> N,T,A Q-values and the N,T,M states after each step. The
        state is set to zero before step t of sequence n where ``resets[n, t]`` (N,T bool); ``state``
        (N,M) is the one before the first step (default: zero)."""
        assert self.memory is not None
        count, steps = images.shape[:2]
        # The encoder and the cell's input weights see all N*T images at once; only the recurrence
        # runs step by step (GRUCell's equations, with its own weights).
        cell = self.memory
        features = self._features(images.flatten(0, 1))
        inputs = F.linear(features, cell.weight_ih, cell.bias_ih).unflatten(0, (count, steps))
        state = self.initial_state(count) if state is None else state
        keep = (~resets).float().unsqueeze(2)
        states = []
        for t in range(steps):
            state = state * keep[:, t]
            reset_in, update_in, new_in = inputs[:, t].chunk(3, dim=1)
            reset_h, update_h, new_h = F.linear(state, cell.weight_hh, cell.bias_hh).chunk(3, dim=1)
            reset_gate = torch.sigmoid(reset_in + reset_h)
            update_gate = torch.sigmoid(update_in + update_h)
            candidate = torch.tanh(new_in + reset_gate * new_h)
            state = (1 - update_gate) * candidate + update_gate * state
            states.append(state)
        stacked = torch.stack(states, dim=1)
        return self._q_values(stacked.flatten(0, 1)).unflatten(0, (count, steps)), stacked

    def forward_with_aux(self, images: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Q-values and the auxiliary head's predictions (raw: the in-view output is a logit)."""
        if self.aux_head is None:
            raise RuntimeError("this QNetwork has no auxiliary head")
        features = self._features(images)
        return self._q_values(features), self.aux_head(features)

    def _features(self, images: torch.Tensor) -> torch.Tensor:
        # Scale and reorder inside the net so replay and act() can keep compact uint8 NHWC.
        return self.features(images.permute(0, 3, 1, 2).float() / 255.0)

    def _q_values(self, features: torch.Tensor) -> torch.Tensor:
        if not self.dueling:
            return self.q_head(features)
        advantages = self.advantage_head(features)
        # Subtracting the mean advantage makes V and A identifiable (Wang et al. 2016).
        return self.value_head(features) + advantages - advantages.mean(dim=1, keepdim=True)

    def parameter_count(self) -> int:
        return sum(p.numel() for p in self.parameters())


def _encoder(name: str, channels: int, image_shape: tuple[int, int, int]) -> nn.Sequential:
    if name == "small":
        return nn.Sequential(
            nn.Conv2d(channels, 16, kernel_size=5, stride=2), nn.ReLU(),
            nn.Conv2d(16, 32, kernel_size=3, stride=2), nn.ReLU(),
            nn.Conv2d(32, 32, kernel_size=3, stride=1), nn.ReLU(),
            nn.Flatten())
    if name == "nature":
        convolutions = nn.Sequential(
            nn.Conv2d(channels, 32, kernel_size=8, stride=4), nn.ReLU(),
            nn.Conv2d(32, 64, kernel_size=4, stride=2), nn.ReLU(),
            nn.Conv2d(64, 64, kernel_size=3, stride=1), nn.ReLU(),
            nn.Flatten())
        with torch.no_grad():
            flat_size = convolutions(torch.zeros(1, channels, *image_shape[:2])).shape[1]
        return nn.Sequential(*convolutions, nn.Linear(flat_size, 512), nn.ReLU())
    raise ValueError(f"unknown encoder {name!r}; known: {', '.join(ENCODERS)}")


def _mlp_head(in_features: int, out_features: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(in_features, 128), nn.ReLU(), nn.Linear(128, out_features))


def copy_weights(source: nn.Module, destination: nn.Module) -> None:
    """In-place copy of every parameter and buffer (what load_state_dict does, without its Python overhead:
    it runs after every update with async_update)."""
    with torch.no_grad():
        for src, dst in zip(source.parameters(), destination.parameters(), strict=True):
            dst.copy_(src)
        for src, dst in zip(source.buffers(), destination.buffers(), strict=True):
            dst.copy_(src)


def describe_network(net: QNetwork) -> str:
    """Layer listing plus parameter count, for the start-of-run log."""
    return f"{net}\ninput (H, W, C) = {net.image_shape}, parameters = {net.parameter_count():,}"


def td_targets(
    rewards: torch.Tensor,
    discounts: torch.Tensor,
    next_q_online: torch.Tensor,
    next_q_target: torch.Tensor,
    double_q: bool,
) -> torch.Tensor:
    """r + discount * Q'(s', a*). Double DQN picks a* with the online net and evaluates it
    with the target net (van Hasselt et al. 2016); vanilla DQN takes the target net's max."""
    if double_q:
        best_actions = next_q_online.argmax(dim=1, keepdim=True)
        next_values = next_q_target.gather(1, best_actions).squeeze(1)
    else:
        next_values = next_q_target.max(dim=1).values
    return rewards + discounts * next_values


def auxiliary_loss(predictions: torch.Tensor, targets: torch.Tensor) -> torch.Tensor:
    """MSE on the regression targets (bearing cos/sin, distance) plus binary cross-entropy on the
    last one (in the view cone), over the samples whose ground truth is known (not NaN)."""
    known = torch.isfinite(targets).all(dim=1)
    if not bool(known.any()):
        return predictions.sum() * 0.0  # keeps the graph, adds nothing
    predictions, targets = predictions[known], targets[known]
    regression = F.mse_loss(predictions[:, :-1], targets[:, :-1])
    in_view = F.binary_cross_entropy_with_logits(predictions[:, -1], targets[:, -1])
    return regression + in_view


def large_margin_loss(q_values: torch.Tensor, actions: torch.Tensor, demonstration: torch.Tensor,
                      margin: float) -> torch.Tensor:
    """DQfD's supervised loss J_E = max_a [Q(s,a) + l(a_E,a)] - Q(s,a_E), with l = ``margin`` but 0 at
    the demonstrated action a_E (``actions``), averaged over the samples flagged in ``demonstration``
    (0 when there are none)."""
    expert = actions.unsqueeze(1)
    margins = torch.full_like(q_values, margin).scatter(1, expert, 0.0)
    per_sample = (q_values + margins).max(dim=1).values - q_values.gather(1, expert).squeeze(1)
    mask = demonstration.float()
    return (per_sample * mask).sum() / mask.sum().clamp(min=1.0)


def random_shift(images: torch.Tensor, pad: int, rng: np.random.Generator) -> torch.Tensor:
    """Each uint8 N,H,W,C image edge-padded by ``pad`` pixels and cropped back to H,W at a random
    offset in [0, 2*pad] per axis (DrQ's random shift); all channels of an image move together."""
    if pad == 0:
        return images
    count, height, width, _ = images.shape
    padded = np.pad(images.numpy(), ((0, 0), (pad, pad), (pad, pad), (0, 0)), mode="edge")
    row_offsets, col_offsets = rng.integers(0, 2 * pad + 1, size=(2, count))
    shifted = np.empty(images.shape, dtype=np.uint8)
    # One slice copy per image: 4-5x faster than a single fancy-indexed gather of the same pixels.
    for k, (row, col) in enumerate(zip(row_offsets, col_offsets)):
        shifted[k] = padded[k, row:row + height, col:col + width]
    return torch.from_numpy(shifted)


class PendingStep(NamedTuple):
    """A step whose n-step return is still being accumulated."""

    obs: np.ndarray
    action: int
    reward: float  # already less step_cost and multiplied by reward_scale
    aux_target: np.ndarray | None = None  # the observation's auxiliary targets (aux_weight > 0)
    demonstration: bool = False  # the teacher's step (DQNConfig.demo_episodes)
    teacher_action: int = -1  # the planner's label for obs (DQNConfig.teacher_labels); -1: none


class NStepReturns:
    """Turns env steps into n-step transitions for the replay buffer.

    A step waits until n steps follow it (then its return is the discounted sum of their rewards,
    bootstrapped from the last next observation) or its episode ends (terminated: no bootstrap;
    truncated or broken off: bootstrapped).
    """

    def __init__(self, n: int, gamma: float, replay: ReplayBuffer) -> None:
        self.n, self.gamma, self.replay = n, gamma, replay
        self.pending: deque[PendingStep] = deque()
        self.last_next_obs: np.ndarray | None = None
        self.last_stored = -1  # global replay index of this episode's latest stored step (-1: none yet)

    def add(self, step: PendingStep, next_obs: np.ndarray, terminated: bool, truncated: bool) -> None:
        self.pending.append(step)
        self.last_next_obs = np.array(next_obs, dtype=np.uint8)
        if terminated:
            self.flush(bootstrap=False)
        elif truncated:
            self.flush(bootstrap=True)
        elif len(self.pending) == self.n:
            self._emit_oldest(bootstrap=True)

    def flush(self, bootstrap: bool) -> None:
        while self.pending:
            self._emit_oldest(bootstrap)
        self.last_next_obs = None
        self.last_stored = -1

    def _emit_oldest(self, bootstrap: bool) -> None:
        """Store the oldest pending step's return over all steps pending after it."""
        assert self.last_next_obs is not None
        discounted_return = sum(step.reward * self.gamma**k for k, step in enumerate(self.pending))
        discount = self.gamma ** len(self.pending) if bootstrap else 0.0
        oldest = self.pending.popleft()
        self.replay.add(oldest.obs, oldest.action, discounted_return, self.last_next_obs, discount, oldest.aux_target,
                        previous=self.last_stored, demonstration=oldest.demonstration,
                        teacher_action=oldest.teacher_action)
        self.last_stored = self.replay.total_added - 1

    def state_dict(self) -> dict[str, Any]:
        return {
            "steps": [{"obs": torch.from_numpy(step.obs.copy()), "action": step.action, "reward": step.reward,
                       **({} if step.aux_target is None else {"aux_target": torch.from_numpy(step.aux_target.copy())}),
                       **({"demonstration": True} if step.demonstration else {}),
                       **({"teacher_action": step.teacher_action} if step.teacher_action >= 0 else {})}
                      for step in self.pending],
            "last_next_obs": None if self.last_next_obs is None else torch.from_numpy(self.last_next_obs.copy()),
            "last_stored": self.last_stored,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.pending = deque(PendingStep(step["obs"].numpy().copy(), int(step["action"]), float(step["reward"]),
                                         step["aux_target"].numpy().copy() if "aux_target" in step else None,
                                         bool(step.get("demonstration", False)),
                                         int(step.get("teacher_action", -1)))
                             for step in state["steps"])
        last = state["last_next_obs"]
        self.last_next_obs = None if last is None else last.numpy().copy()
        self.last_stored = int(state.get("last_stored", -1))  # absent from states that predate sequences


class BackgroundUpdate:
    """async_update's one worker thread and its one update in flight."""

    def __init__(self, torch_threads: int) -> None:
        self._threads = torch_threads
        self.worker: ThreadPoolExecutor | None = None  # started by the first update: evaluation never starts it
        self._in_flight: Future[float] | None = None

    @property
    def running(self) -> bool:
        return self._in_flight is not None

    def start(self, update: Callable[[ReplayBatch], float], batch: ReplayBatch) -> None:
        if self.worker is None:
            # OpenMP's thread count is per thread: the worker sets its own, or it would use every core.
            self.worker = ThreadPoolExecutor(1, thread_name_prefix="dqn-update", initializer=torch.set_num_threads,
                                             initargs=(self._threads,))
        self._in_flight = self.worker.submit(update, batch)

    def wait(self) -> float | None:
        """The running update's loss once it is done; None if none runs."""
        if self._in_flight is None:
            return None
        loss = self._in_flight.result()
        self._in_flight = None
        return loss


class DQNLearner:
    """Online/target nets, Adam, replay and n-step returns, with exact resume."""

    def __init__(self, cfg: DQNConfig) -> None:
        self.cfg = cfg
        torch.set_num_threads(cfg.torch_threads)
        torch.manual_seed(cfg.seed)
        self.aux_size = len(AUX_TARGET_NAMES) if cfg.aux_weight > 0 else 0
        self.online = QNetwork(cfg.observation_shape, cfg.num_actions, cfg.dueling, self.aux_size, cfg.encoder,
                               cfg.memory_size)
        self.target = copy.deepcopy(self.online)
        self.target.requires_grad_(False)
        # The net act() uses: the online net itself, or (async_update) a copy refreshed when an update lands.
        self.actor = copy.deepcopy(self.online).requires_grad_(False) if cfg.async_update else self.online
        self.background = BackgroundUpdate(cfg.torch_threads)  # async_update
        self.optimizer = torch.optim.Adam(self.online.parameters(), lr=cfg.learning_rate, eps=cfg.adam_eps)
        # Spawned children do not depend on how many are spawned: the third left the first two as they were.
        act_seed, replay_seed, augment_seed = np.random.SeedSequence(cfg.seed).spawn(3)
        self.act_rng = np.random.default_rng(act_seed)
        self.augment_rng = np.random.default_rng(augment_seed)  # draws only in train_step, one update at a time
        self.replay = ReplayBuffer(cfg.buffer_size, cfg.observation_shape, replay_seed, self.aux_size,
                                   sequences=cfg.memory_size > 0, labels=cfg.teacher_labels)
        self.returns = NStepReturns(cfg.n_step, cfg.gamma, self.replay)
        # Several robots in one run: one n-step stream per robot (robot 0's is ``returns``). Each
        # stream is empty between episodes, which is when checkpoints are written.
        self._streams: dict[int, NStepReturns] = {0: self.returns}
        self.env_steps = 0
        self.gradient_steps = 0
        self.episodes_done = 0
        self.last_train_env_step = -1  # guards against two updates for one env step
        self.last_target_sync_env_step = 0
        # A recurrent net's state per robot, within its current episode (never saved: see memory_size).
        self.memory_states: dict[int, torch.Tensor] = {}

    # ----------------------------------------------------------------- acting
    def act(self, obs: np.ndarray, epsilon: float, robot: int = 0, first: bool = False) -> tuple[int, np.ndarray]:
        """Epsilon-greedy action and the online net's Q-values (always, for monitoring).

        A recurrent learner keeps each robot's state from one call to the next: ``first`` says
        ``obs`` is the first of an episode (the state starts from zero), ``robot`` whose it is."""
        return self.act_batch([obs], [epsilon], [robot], [first])[0]

    def act_batch(self, observations: Sequence[np.ndarray], epsilons: Sequence[float], robots: Sequence[int],
                  firsts: Sequence[bool]) -> list[tuple[int, np.ndarray]]:
        """``act`` for several robots at once: one forward pass over their observations (what N
        robots stepping together cost about as much as one), then each robot's epsilon-greedy draw in
        the order given, as that many ``act`` calls would draw."""
        if not len(observations) == len(epsilons) == len(robots) == len(firsts) > 0:
            raise ValueError("act_batch needs one epsilon, robot and first flag per observation, and one at least")
        if len(set(robots)) != len(robots):
            raise ValueError(f"act_batch: each robot acts once per call, got {list(robots)}")
        for obs in observations:
            self._check_obs(obs, "obs")
        # The copy also makes read-only camera buffers acceptable to torch.
        images = torch.from_numpy(np.stack([np.asarray(obs, dtype=np.uint8) for obs in observations]))
        with torch.no_grad():
            if self.cfg.memory_size:
                states = torch.cat([self._memory_state(robot, first) for robot, first in zip(robots, firsts)])
                q_batch, states = self.actor.step(images, states)
                for row, robot in enumerate(robots):
                    self.memory_states[robot] = states[row:row + 1]
            else:
                q_batch = self.actor(images)
        chosen = []
        for q_values, epsilon in zip(q_batch.numpy(), epsilons):
            if self.act_rng.random() < epsilon:
                action = int(self.act_rng.integers(self.cfg.num_actions))
            else:
                action = int(np.argmax(q_values))
            chosen.append((action, q_values.astype(np.float32, copy=False)))
        return chosen

    def _memory_state(self, robot: int, first: bool) -> torch.Tensor:
        state = self.memory_states.get(robot)
        return self.actor.initial_state(1) if first or state is None else state

    # ------------------------------------------------------------ experience
    def observe(
        self,
        obs: np.ndarray,
        action: int,
        reward: float,
        next_obs: np.ndarray,
        terminated: bool,
        truncated: bool,
        stalled: bool = False,
        robot: int = 0,
        aux_target: tuple[float, ...] | None = None,
        demonstration: bool = False,
        teacher_action: int | None = None,
    ) -> None:
        """Feed one env transition; n-step transitions go to replay when complete. ``stalled``: the
        robot neither moved nor turned in it (task.stalled), which costs ``stall_penalty``;
        ``robot``: which of several robots stepping at once took it (each has its own n-step stream);
        ``aux_target``: task.victim_targets at ``obs`` (used with aux_weight > 0; None: unknown);
        ``demonstration``: the teacher chose the action (demo_episodes), replay keeps it for good;
        ``teacher_action``: the planner's label for ``obs`` (teacher_labels; None: no label)."""
        self._check_obs(obs, "obs")
        self._check_obs(next_obs, "next_obs")
        if not 0 <= action < self.cfg.num_actions:
            raise ValueError(f"action {action} outside [0, {self.cfg.num_actions})")
        if demonstration and not self.cfg.demo_episodes:
            raise ValueError("a demonstration needs demo_episodes > 0 (without, no loss would learn from it)")
        cost = self.cfg.step_cost + (self.cfg.stall_penalty if stalled else 0.0)
        learned_reward = (float(reward) - cost) * self.cfg.reward_scale
        aux = None  # unknown: the replay buffer stores NaN for it
        if self.aux_size and aux_target is not None:
            aux = np.asarray(aux_target, np.float32)
            if aux.shape != (self.aux_size,):
                raise ValueError(f"aux_target must have {self.aux_size} values {AUX_TARGET_NAMES}, got {aux.shape}")
        label = -1
        if teacher_action is not None and self.cfg.teacher_labels:
            if not 0 <= teacher_action < self.cfg.num_actions:
                raise ValueError(f"teacher_action {teacher_action} outside [0, {self.cfg.num_actions})")
            label = int(teacher_action)
        step = PendingStep(np.array(obs, dtype=np.uint8), int(action), learned_reward, aux, demonstration, label)
        self._stream(robot).add(step, next_obs, terminated, truncated)
        self.env_steps += 1
        if terminated or truncated:
            self.episodes_done += 1

    def _stream(self, robot: int) -> NStepReturns:
        if robot not in self._streams:
            self._streams[robot] = NStepReturns(self.cfg.n_step, self.cfg.gamma, self.replay)
        return self._streams[robot]

    @property
    def pending(self) -> deque[PendingStep]:
        """The steps (of robot 0) whose n-step return is not complete yet."""
        return self.returns.pending

    # -------------------------------------------------------------- learning
    def train_step_if_due(self) -> float | None:
        """One gradient step when due, and the target copy when due.

        Returns the loss of the update that finished here (with async_update: the one started at
        the previous call that trained), or None.
        """
        losses = []
        if self._train_due():
            self.last_train_env_step = self.env_steps
            losses.append(self.settle())  # one update at a time, in order
            batch = self.sample_batch()
            if self.cfg.async_update:
                self.background.start(self.train_step, batch)
            else:
                losses.append(self.train_step(batch))
        # Counted in env steps and independent of training: a copy every
        # target_update_interval env steps, even if some calls were skipped.
        interval = self.cfg.target_update_interval
        if self.env_steps // interval > self.last_target_sync_env_step // interval:
            losses.append(self.settle())  # the target copies the online net after every update so far
            self.sync_target()
        landed = [loss for loss in losses if loss is not None]
        return float(np.mean(landed)) if landed else None

    def settle(self) -> float | None:
        """Waits for a background update (async_update), then acts with its weights; returns its loss.

        The trainer calls it at every episode end, so checkpoints and resumed runs see the same state.
        """
        loss = self.background.wait()
        if loss is not None:
            copy_weights(self.online, self.actor)
        return loss

    def _train_due(self) -> bool:
        return (
            self.env_steps >= self.cfg.learning_starts
            and len(self.replay) >= self.cfg.batch_size
            and self.env_steps % self.cfg.train_frequency == 0
            and self.env_steps != self.last_train_env_step
        )

    def sample_batch(self) -> ReplayBatch | SequenceBatch:
        """One batch of what train_step learns from: transitions, or sequences for a recurrent net."""
        if not self.cfg.memory_size:
            return self.replay.sample(self.cfg.batch_size)
        return self.replay.sample_sequences(self.cfg.batch_size, self.cfg.burn_in + self.cfg.sequence_length)

    def sync_target(self) -> None:
        self.target.load_state_dict(self.online.state_dict())
        self.last_target_sync_env_step = self.env_steps

    def train_step(self, batch: ReplayBatch | SequenceBatch) -> float:
        """Sample given: (augment), no_grad target, gather Q(s, a), loss, backward, clip, step."""
        if isinstance(batch, SequenceBatch):
            return self._optimize(self._sequence_loss(batch))
        observations = random_shift(batch.observations, self.cfg.augment_shift, self.augment_rng)
        next_observations = random_shift(batch.next_observations, self.cfg.augment_shift, self.augment_rng)
        with torch.no_grad():
            next_q_target = self.target(next_observations)
            next_q_online = self.online(next_observations) if self.cfg.double_q else next_q_target
            targets = td_targets(batch.rewards, batch.discounts, next_q_online, next_q_target, self.cfg.double_q)
        if self.aux_size:
            q_values, aux_predictions = self.online.forward_with_aux(observations)
        else:
            q_values = self.online(observations)
        q_taken = q_values.gather(1, batch.actions.unsqueeze(1)).squeeze(1)
        loss = TD_LOSSES[self.cfg.loss](q_taken, targets)
        if self.aux_size:
            assert batch.aux_targets is not None
            loss = loss + self.cfg.aux_weight * auxiliary_loss(aux_predictions, batch.aux_targets)
        if self.cfg.teacher_labels and batch.teacher_actions is not None:  # None: a batch made by hand
            labelled = batch.teacher_actions >= 0
            loss = loss + self.cfg.demo_weight * large_margin_loss(q_values, batch.teacher_actions.clamp(min=0),
                                                                   labelled, self.cfg.demo_margin)
        elif self.cfg.demo_episodes and batch.demonstration is not None:
            loss = loss + self.cfg.demo_weight * large_margin_loss(q_values, batch.actions, batch.demonstration,
                                                                   self.cfg.demo_margin)
        return self._optimize(loss)

    def pretrain(self) -> list[float]:
        """DQfD's pre-training: demo_pretrain_steps gradient steps on replay, the target net copied every
        target_update_interval // train_frequency of them; their losses. The trainer calls it once,
        right after the last demonstration episode."""
        self.settle()
        copy_every = max(1, self.cfg.target_update_interval // self.cfg.train_frequency)
        losses = []
        for step in range(1, self.cfg.demo_pretrain_steps + 1):
            losses.append(self.train_step(self.sample_batch()))
            if step % copy_every == 0:
                self.sync_target()
        if self.actor is not self.online:
            copy_weights(self.online, self.actor)
        return losses

    def _sequence_loss(self, batch: SequenceBatch) -> torch.Tensor:
        """The TD loss of a recurrent net over the last sequence_length steps of each sequence.

        Both nets unroll from a zero state at each sequence's first valid step; the first burn_in
        steps only warm the online state up (no gradient, no loss: R2D2's burn-in). The bootstrap
        value of step t is the target net's one step further on, from its state after t, with
        next_obs (n steps on: for n > 1 the state skips the n - 1 frames between).
        """
        burn_in = self.cfg.burn_in
        valid = batch.valid
        # Zero state before the window and after a padded (invalid) step, i.e. at the first valid one.
        resets = torch.cat([torch.ones_like(valid[:, :1]), ~valid[:, :-1]], dim=1)
        learned = slice(burn_in, None)
        next_images = batch.next_observations[:, learned].flatten(0, 1)
        with torch.no_grad():
            _, target_states = self.target.unroll(batch.observations, resets)
            next_q_target, _ = self.target.step(next_images, target_states[:, learned].flatten(0, 1))
            start = None
            if burn_in:
                _, warm = self.online.unroll(batch.observations[:, :burn_in], resets[:, :burn_in])
                start = warm[:, -1]
        q_values, online_states = self.online.unroll(batch.observations[:, learned], resets[:, learned], start)
        with torch.no_grad():
            next_q_online = (self.online.step(next_images, online_states.detach().flatten(0, 1))[0]
                             if self.cfg.double_q else next_q_target)
            targets = td_targets(batch.rewards[:, learned].flatten(), batch.discounts[:, learned].flatten(),
                                 next_q_online, next_q_target, self.cfg.double_q)
        q_taken = q_values.flatten(0, 1).gather(1, batch.actions[:, learned].reshape(-1, 1)).squeeze(1)
        errors = TD_LOSSES[self.cfg.loss](q_taken, targets, reduction="none")
        mask = valid[:, learned].flatten().float()
        return (errors * mask).sum() / mask.sum()  # every sequence's last step is valid: never 0/0

    def _optimize(self, loss: torch.Tensor) -> float:
        """Backward, clip, step."""
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        if self.cfg.max_grad_norm is not None:
            nn.utils.clip_grad_norm_(self.online.parameters(), self.cfg.max_grad_norm)
        self.optimizer.step()
        self.gradient_steps += 1
        return float(loss.item())

    # ---------------------------------------------------------- persistence
    def state_dict(self, include_replay_storage: bool = True) -> dict[str, Any]:
        """Everything for a bit-identical CPU resume, safe for torch.load(weights_only=True).

        With include_replay_storage=False the replay storage is left to a ReplayJournal,
        which must have been flushed right before (see ReplayJournal).
        """
        if self.background.running:
            raise RuntimeError("state_dict() while an update is running: call settle() first")
        if any(stream.pending for robot, stream in self._streams.items() if robot != 0):
            raise RuntimeError("state_dict() while a robot other than 0 is inside an episode")
        return {
            "format_version": STATE_FORMAT_VERSION,
            "config": self.cfg.to_dict(),
            "online": self.online.state_dict(),
            "target": self.target.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "counters": self._counters(),
            "n_step": self.returns.state_dict(),
            "act_rng": generator_state(self.act_rng),
            "augment_rng": generator_state(self.augment_rng),
            "torch_rng": torch.get_rng_state(),
            "replay": self.replay.state_dict(include_storage=include_replay_storage),
        }

    def load_state_dict(self, state: dict[str, Any], journal: ReplayJournal | None = None) -> None:
        """Resume from ``state_dict()``; pass the journal if replay storage was not included."""
        self._check_compatible(state)
        self.target.load_state_dict(state["target"])
        self.optimizer.load_state_dict(state["optimizer"])
        for name, value in state["counters"].items():
            setattr(self, name, int(value))
        self.returns.load_state_dict(state["n_step"])
        for robot, stream in self._streams.items():
            if robot != 0:
                stream.pending.clear()
                stream.last_next_obs = None
                stream.last_stored = -1
        set_generator_state(self.act_rng, state["act_rng"])
        if "augment_rng" in state:  # absent from checkpoints that predate augmentation (which never drew from it)
            set_generator_state(self.augment_rng, state["augment_rng"])
        torch.set_rng_state(state["torch_rng"])
        self._load_replay_state(state["replay"], journal)
        self.load_online_weights(state["online"])

    def load_online_weights(self, weights: dict[str, torch.Tensor]) -> None:
        """Online (and acting) weights only: what evaluation needs from a checkpoint."""
        self.settle()
        self.memory_states.clear()
        self.online.load_state_dict(weights)
        if self.actor is not self.online:
            copy_weights(self.online, self.actor)

    def _check_compatible(self, state: dict[str, Any]) -> None:
        if state.get("format_version") != STATE_FORMAT_VERSION:
            raise ValueError(f"state format {state.get('format_version')!r}, expected {STATE_FORMAT_VERSION}")
        # The preset is a label: a run trained as `strong_stall` resumes as today's identical `strong`.
        saved = {**saved_config(state["config"]).to_dict(), "preset": self.cfg.preset}
        current = self.cfg.to_dict()
        if saved != current:
            differences = [
                f"{key}: checkpoint={saved.get(key)!r} current={current.get(key)!r}"
                for key in sorted(set(saved) | set(current))
                if saved.get(key) != current.get(key)
            ]
            raise ValueError("checkpoint config differs from the learner's config: " + "; ".join(differences))

    def _load_replay_state(self, replay_state: dict[str, Any], journal: ReplayJournal | None) -> None:
        if "storage" in replay_state:
            self.replay.load_state_dict(replay_state)
        elif journal is None:
            raise ValueError("checkpoint has no replay storage: pass the run's ReplayJournal to load_state_dict")
        else:
            journal.restore(self.replay, replay_state)

    def _counters(self) -> dict[str, int]:
        names = (
            "env_steps",
            "gradient_steps",
            "episodes_done",
            "last_train_env_step",
            "last_target_sync_env_step",
        )
        return {name: getattr(self, name) for name in names}

    def _check_obs(self, obs: np.ndarray, name: str) -> None:
        if obs.shape != self.cfg.observation_shape or obs.dtype != np.uint8:
            raise ValueError(
                f"{name} must be uint8 with shape {self.cfg.observation_shape}, got {obs.dtype} {obs.shape}"
            )
