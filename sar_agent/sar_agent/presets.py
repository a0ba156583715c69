"""The learner presets the product ships, and the experiments registry beside it (pure, no ROS).

A preset is one complete, read-only definition: every ``DQNConfig`` field but ``preset`` (its
name) and ``seed`` (the run's). None is derived from another, so none changes when another does;
``tests/unit/test_presets.py`` compares every resolved preset with a committed snapshot.

Experiments (configurations measured once, kept to reproduce their rows in docs/results.md) are
YAML files shipped with this package, ``sar_agent/experiments/<name>.yaml``: what they tested, their
outcome, their complete learner fields (frozen: what was measured, whatever a preset becomes), and
how they differ from their parent, the preset or experiment nearest to them (``parent``, and
``changes``: the fields that differ). ``-p experiment:=<name or path>`` trains one, from any
working directory.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Any

import yaml

from sar_agent.dqn import DQNConfig, config_from_fields

# The paper's protocol, shared by every preset: 400 episodes in 8 parts of 50, epsilon 1 -> 0.1
# over the first 25 episodes of each part, batch 32, a 50k buffer, 1000 steps before learning and
# between target copies, one gradient step every 4 env steps (Mnih et al.).
_PROTOCOL: Mapping[str, Any] = MappingProxyType(dict(
    image_shape=(39, 52, 3), num_actions=5, batch_size=32, buffer_size=50_000, learning_starts=1000,
    train_frequency=4, target_update_interval=1000, epsilon_start=1.0, epsilon_end=0.1, episodes_per_part=50,
    epsilon_decay_episodes=25, torch_threads=1, validation_episodes=0, validation_from_part=1, augment_shift=0,
    step_cost=0.0, aux_weight=0.0, encoder="small", memory_size=0, sequence_length=8, burn_in=4, layout="",
    demo_episodes=0, demo_margin=0.8, demo_weight=1.0, demo_pretrain_steps=0, teacher="baseline",
    teacher_labels=False, teacher_labels_in_view=False, teacher_mix=0.0, teacher_mix_episodes=0,
    teacher_escape=False))

PRESETS: Mapping[str, Mapping[str, Any]] = MappingProxyType({
    # The paper's modified DQN: vanilla max target, MSE, one frame, no clipping. lr 2.5e-4 with
    # PyTorch's default Adam eps is the usual DQN step size (Mnih et al.: 2.5e-4 with RMSProp);
    # the paper gives none. gamma 0.9, which the paper does not give either: in a static arena a
    # greedy policy fails by repeating itself at 0 reward, and at 0.99 such a loop is worth too
    # close to the best action's value for the network to tell apart (docs/results.md).
    "paper": MappingProxyType({
        **_PROTOCOL, "frame_stack": 1, "gamma": 0.9, "learning_rate": 2.5e-4, "adam_eps": 1e-8,
        "double_q": False, "dueling": False, "n_step": 1, "loss": "mse", "max_grad_norm": None,
        "reward_scale": 1.0, "stall_penalty": 0.0, "async_update": False, "randomization": ""}),
    # Standard DQN fixes for a small sample budget at the paper's learning rate: double DQN, a
    # dueling head, 3-step returns, Huber loss, gradient-norm clip 10, rewards x 0.1 (TD errors in
    # Huber's quadratic zone), Adam eps 1.5e-4 (Rainbow/Dopamine). Two stacked frames, so a robot
    # stuck against a box and one driving along it no longer look the same; updates overlapped with
    # acting (async_update); a learner-side cost of 2 for each step that left the robot stuck.
    "strong": MappingProxyType({
        **_PROTOCOL, "frame_stack": 2, "gamma": 0.9, "learning_rate": 2.5e-4, "adam_eps": 1.5e-4,
        "double_q": True, "dueling": True, "n_step": 3, "loss": "huber", "max_grad_norm": 10.0,
        "reward_scale": 0.1, "stall_penalty": 2.0, "async_update": True, "randomization": ""}),
    # `strong` with Mnih et al. 2015's NatureCNN encoder (32/64/64 channels, 8/4/3 kernels, a
    # 512-unit layer; SB3's CnnPolicy) in place of the paper's small CNN: over three seeds the best
    # learner here (docs/results.md, "A larger encoder").
    "strong_nature": MappingProxyType({
        **_PROTOCOL, "frame_stack": 2, "gamma": 0.9, "learning_rate": 2.5e-4, "adam_eps": 1.5e-4,
        "double_q": True, "dueling": True, "n_step": 3, "loss": "huber", "max_grad_norm": 10.0,
        "reward_scale": 0.1, "stall_penalty": 2.0, "async_update": True, "randomization": "",
        "encoder": "nature"}),
    # `strong`, trained on randomized light, colours, camera effects and actuation
    # (sar_sim.randomization.RANDOMIZATIONS["train"]): for cameras that are not TinyRenderer's.
    "strong_dr": MappingProxyType({
        **_PROTOCOL, "frame_stack": 2, "gamma": 0.9, "learning_rate": 2.5e-4, "adam_eps": 1.5e-4,
        "double_q": True, "dueling": True, "n_step": 3, "loss": "huber", "max_grad_norm": 10.0,
        "reward_scale": 0.1, "stall_penalty": 2.0, "async_update": True, "randomization": "train"}),
    # A policy that looks for the victim, for arenas that do not say where it is: `strong_nature`
    # with four stacked frames, trained on the `anywhere` layout (victim and robot uniform over the
    # floor) and taught by the planner over the true map (DAgger: its action labels every step,
    # large-margin loss, weight 3, and it takes a step with chance 0.5, falling to 0 at episode
    # 300); epsilon 0.3 -> 0.05 in each part (docs/results.md, "Where the arena tells nothing").
    "deploy": MappingProxyType({
        **_PROTOCOL, "frame_stack": 4, "gamma": 0.9, "learning_rate": 2.5e-4, "adam_eps": 1.5e-4,
        "double_q": True, "dueling": True, "n_step": 3, "loss": "huber", "max_grad_norm": 10.0,
        "reward_scale": 0.1, "stall_penalty": 2.0, "async_update": True, "randomization": "",
        "encoder": "nature", "epsilon_start": 0.3, "epsilon_end": 0.05, "layout": "anywhere",
        "demo_weight": 3.0, "teacher": "planner", "teacher_labels": True, "teacher_labels_in_view": False,
        "teacher_mix": 0.5, "teacher_mix_episodes": 300}),
})

# Package data beside this module, so a name resolves wherever the node runs (installed or from the repository).
EXPERIMENTS_DIR = Path(__file__).resolve().parent / "experiments"


def make_config(preset: str, **overrides: Any) -> DQNConfig:
    """A product preset's config, with individual fields overridden (e.g. seed=3)."""
    if preset not in PRESETS:
        raise ValueError(f"unknown preset {preset!r}; presets: {', '.join(PRESETS)} "
                         f"(earlier configurations are experiments: -p experiment:=NAME, {EXPERIMENTS_DIR}/)")
    return config_from_fields({**PRESETS[preset], **overrides, "preset": preset}, "in the overrides")


@dataclass(frozen=True)
class Experiment:
    """One registered experiment: what it tested, its outcome, when, its learner, and how that
    learner differs from its parent's."""

    name: str
    tested: str
    outcome: str
    measured: str  # a date and the commit that reported it
    learner: Mapping[str, Any]  # every field: what trains, even after the parent changes
    parent: str  # a preset or another experiment
    changes: Mapping[str, Any]  # the learner fields that differ from the parent's

    def config(self, **overrides: Any) -> DQNConfig:
        return config_from_fields({**self.learner, **overrides, "preset": self.name}, f"in experiment {self.name}")

    def derived(self, root: Path = EXPERIMENTS_DIR) -> dict[str, Any]:
        """The parent's fields with the changes applied: the learner, while the parent still holds
        what it held when this experiment was measured (tests/unit/test_presets.py checks)."""
        return {**learner_fields(self.parent, root), **self.changes}


def experiment_path(source: str | Path, root: Path = EXPERIMENTS_DIR) -> Path:
    """A path as given, or ``<root>/<name>.yaml`` for a bare name."""
    path = Path(source)
    return path if path.suffix in (".yaml", ".yml") else root / f"{source}.yaml"


def load_experiment(source: str | Path, root: Path = EXPERIMENTS_DIR) -> Experiment:
    path = experiment_path(source, root)
    if not path.is_file():
        known = sorted(p.stem for p in root.glob("*.yaml")) if root.is_dir() else []
        raise FileNotFoundError(f"no experiment {path} (known in {root}: {', '.join(known) or 'none'})")
    document = yaml.safe_load(path.read_text())
    missing = {"tested", "outcome", "measured", "learner", "parent", "changes"} - set(document or {})
    if missing:
        raise ValueError(f"experiment {path} lacks {sorted(missing)}")
    return Experiment(path.stem, str(document["tested"]), str(document["outcome"]), str(document["measured"]),
                      MappingProxyType(dict(document["learner"])), str(document["parent"]),
                      MappingProxyType(dict(document["changes"])))


def learner_fields(name: str, root: Path = EXPERIMENTS_DIR) -> Mapping[str, Any]:
    """Every learner field of a product preset, else of the registered experiment (``root/<name>.yaml``)."""
    return PRESETS[name] if name in PRESETS else load_experiment(name, root).learner


def config_named(name: str, root: Path = EXPERIMENTS_DIR, **overrides: Any) -> DQNConfig:
    """The product preset of that name, else the registered experiment (``root/<name>.yaml``):
    what tests and benchmarks take by name, as ``paper_protocol.sh`` does."""
    if name in PRESETS:
        return make_config(name, **overrides)
    return load_experiment(name, root).config(**overrides)


def learner_config(preset: str = "paper", experiment: str = "", **overrides: Any) -> DQNConfig:
    """What a run trains: the experiment when one is named (a name in EXPERIMENTS_DIR or a path to
    its YAML), else the product preset; ``overrides`` set individual fields."""
    if experiment:
        return load_experiment(experiment).config(**overrides)
    return make_config(preset, **overrides)
