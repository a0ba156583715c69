"""The learner's configuration: DQNConfig, its validation, the exploration schedule and the names
a config may take (TD losses, encoders, teachers)."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any, Literal

import torch
import torch.nn.functional as F

from sar_sim.arena import LAYOUTS
from sar_sim.randomization import RANDOMIZATIONS

# QNetwork's valid convolutions (5/2, 3/2, 3/1) need at least 17 pixels per side.
MIN_IMAGE_SIDE = 17
# The TD losses DQNConfig.loss names.
TD_LOSSES: Mapping[str, Callable[..., torch.Tensor]] = MappingProxyType({"huber": F.smooth_l1_loss, "mse": F.mse_loss})
# The encoders QNetwork can take, and the smallest image side each one's valid convolutions allow.
ENCODERS: Mapping[str, int] = MappingProxyType({"small": MIN_IMAGE_SIDE, "nature": 36})
# Who may teach (DQNConfig.teacher): the camera-only controller, the planner over the true map, or
# the search teacher (the true map, but the victim only once in sight).
BASELINE_TEACHER, PLANNER_TEACHER, SEARCH_TEACHER = "baseline", "planner", "search"
TEACHERS = (BASELINE_TEACHER, PLANNER_TEACHER, SEARCH_TEACHER)
MAP_TEACHERS = (PLANNER_TEACHER, SEARCH_TEACHER)  # those that read the true map: they label and mix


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
    # Who teaches: ``baseline`` (the camera-only controller, sar_agent.baseline), ``planner`` (a
    # shortest-path planner over the true map, sar_agent.planner: it reads the arena, the robot's
    # pose and the victim's, so it can teach in simulation only) or ``search`` (the same planner,
    # told the victim's position only once it is in sight, searching until then:
    # sar_agent.search_teacher). It drives the demo_episodes and, the map teachers only, labels and
    # mixes below.
    teacher: str = "baseline"
    # DAgger (Ross et al. 2011) inside DQN: the planner labels every training step with the action it
    # would take from the robot's pose there, and the large margin loss (demo_margin, demo_weight)
    # pulls the labelled action up in every labelled sample. Why: demonstrations alone cover only the
    # teacher's own states; a student that strays learns nothing about getting back, while labels on
    # the student's own states do teach it (the teacher knows the way from anywhere).
    teacher_labels: bool = False
    # Label only the steps whose frame shows the victim (the baseline controller's camera-only
    # detector on the latest frame). Why: where the camera does not show it, the planner's label
    # depends on what the student cannot see, so copying it teaches no way of looking; those steps
    # are left to the TD loss, whose returns do reward finding the victim.
    teacher_labels_in_view: bool = False
    # The chance that a training step takes the planner's action instead of the student's
    # (epsilon-greedy) one, falling linearly to 0 at episode teacher_mix_episodes: DAgger's beta,
    # so early episodes reach the victim and replay holds the way there from the start.
    teacher_mix: float = 0.0
    teacher_mix_episodes: int = 0
    # Where the robot did not move over its last step (task.stalled), the map teacher's label is a
    # turn on the spot (the better of the two by its rollout). Why: pressed against a box, the
    # planner's ideal kinematics see an arc make progress that the wheels cannot, so its label kept
    # a stuck student pushing; half the greedy failures of `deploy` end that way (docs/results.md).
    teacher_escape: bool = False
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


# Records a problem when ``ok`` is false: what _config_problems hands each group of checks.
Check = Callable[[bool, str], None]


def _config_problems(cfg: DQNConfig) -> list[str]:
    """Human-readable reasons why ``cfg`` is nonsense (empty list if it is fine)."""
    problems: list[str] = []

    def check(ok: bool, message: str) -> None:
        if not ok:
            problems.append(message)

    _check_image(cfg, check)
    # Sides compare only once image_shape is three ints; any problem above (preset, frame_stack) skips it too.
    if not problems:
        _check_image_size(cfg, check)
    _check_learning(cfg, check)
    _check_schedule(cfg, check)
    _check_options(cfg, check)
    _check_teaching(cfg, check)
    _check_recurrent(cfg, check)
    check(isinstance(cfg.seed, int) and cfg.seed >= 0, f"seed must be an int >= 0, got {cfg.seed!r}")
    return problems


def _check_image(cfg: DQNConfig, check: Check) -> None:
    """The preset's name and what the network sees: frames per observation and the image's shape."""
    check(isinstance(cfg.preset, str) and cfg.preset != "", f"preset must be a non-empty string, got {cfg.preset!r}")
    check(isinstance(cfg.frame_stack, int) and 1 <= cfg.frame_stack <= 8,
          f"frame_stack must be an int in [1, 8], got {cfg.frame_stack!r}")
    shape = cfg.image_shape
    check(
        isinstance(shape, tuple) and len(shape) == 3 and all(isinstance(s, int) for s in shape),
        f"image_shape must be a tuple (H, W, C) of ints, got {shape!r}",
    )


def _check_image_size(cfg: DQNConfig, check: Check) -> None:
    """The image is large enough for the encoder's valid convolutions (image_shape is three ints)."""
    shape = cfg.image_shape
    height, width, channels = shape
    side = ENCODERS.get(cfg.encoder, MIN_IMAGE_SIDE)
    check(
        min(height, width) >= side and channels >= 1,
        f"image_shape {shape} too small: QNetwork's {cfg.encoder} encoder needs H, W >= {side} and C >= 1",
    )


def _check_learning(cfg: DQNConfig, check: Check) -> None:
    """The network, optimiser, TD targets and rewards."""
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


def _check_schedule(cfg: DQNConfig, check: Check) -> None:
    """Exploration and the protocol's parts and validation."""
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


def _check_options(cfg: DQNConfig, check: Check) -> None:
    """Augmentation, threads, what the simulator varies, the auxiliary loss, the encoder and memory."""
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


def _check_teaching(cfg: DQNConfig, check: Check) -> None:
    """Demonstrations, labels and the teacher's mix."""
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
    check(isinstance(cfg.teacher_labels_in_view, bool),
          f"teacher_labels_in_view must be a bool, got {cfg.teacher_labels_in_view!r}")
    check(not cfg.teacher_labels_in_view or cfg.teacher_labels, "teacher_labels_in_view needs teacher_labels")
    check(math.isfinite(cfg.teacher_mix) and 0.0 <= cfg.teacher_mix <= 1.0,
          f"teacher_mix must be in [0, 1], got {cfg.teacher_mix}")
    check(isinstance(cfg.teacher_mix_episodes, int) and cfg.teacher_mix_episodes >= 0,
          f"teacher_mix_episodes must be an int >= 0, got {cfg.teacher_mix_episodes!r}")
    check((cfg.teacher_mix > 0) == (cfg.teacher_mix_episodes > 0),
          "teacher_mix and teacher_mix_episodes must be both 0 or both > 0")
    check(isinstance(cfg.teacher_escape, bool), f"teacher_escape must be a bool, got {cfg.teacher_escape!r}")
    check(not cfg.teacher_escape or cfg.teacher_labels or cfg.teacher_mix > 0,
          "teacher_escape needs teacher_labels or teacher_mix (it changes the map teacher's labels)")
    if cfg.teacher_labels or cfg.teacher_mix:
        check(cfg.teacher in MAP_TEACHERS, "teacher_labels and teacher_mix need teacher 'planner' or 'search' (the "
              "baseline acts on its own episode's frames, so it cannot label another policy's steps)")


def _check_recurrent(cfg: DQNConfig, check: Check) -> None:
    """The options a recurrent net (memory_size > 0) does not combine with."""
    if cfg.memory_size:  # what the recurrent path does not implement
        check(cfg.aux_weight == 0, "aux_weight must be 0 with memory_size > 0 (no auxiliary head on a recurrent net)")
        check(cfg.augment_shift == 0, "augment_shift must be 0 with memory_size > 0 (no shifts of sequences)")
        check(cfg.demo_episodes == 0,
              "demo_episodes must be 0 with memory_size > 0 (sequences do not skip the demonstrations' slots)")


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
