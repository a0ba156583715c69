"""Presets are data: complete, read-only, snapshot-tested; experiments live beside them, each its parent
(a preset or experiment) with a few changes, and still load."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import pytest
import torch

from sar_agent.checkpoint import save_checkpoint
from sar_agent.dqn import DQNConfig, DQNLearner
from sar_agent.envs import DirectEnv
from sar_agent.presets import PRESETS, learner_config, learner_fields, load_experiment, make_config
from sar_agent.trainer import CHECKPOINT_NAME, RunConfig, Runner, learner_from_checkpoint

from configs import ALL_NAMES, EXPERIMENT_NAMES, EXPERIMENTS, config_named, image_shape_for

SNAPSHOT = Path(__file__).resolve().parent / "snapshots" / "presets.txt"
FIELDS = {f.name for f in dataclasses.fields(DQNConfig)} - {"preset", "seed"}


def resolved() -> str:
    """Every product preset's fully resolved config, one ``name = value`` per field."""
    return "".join(f"[{name}]\n{make_config(name).describe()}\n\n" for name in PRESETS)


HEADER = "# Every product preset, fully resolved. A preset changes only with this file: {}\n"
REGENERATE = "PYTHONPATH=tests .venv/bin/python tests/unit/test_presets.py"


def test_every_preset_resolves_to_its_committed_snapshot() -> None:
    assert SNAPSHOT.read_text() == HEADER.format(REGENERATE) + resolved()


def test_presets_are_complete_and_read_only() -> None:
    assert list(PRESETS) == ["paper", "strong", "strong_nature", "strong_dr", "deploy"]
    for name, fields in PRESETS.items():
        assert set(fields) == FIELDS, (name, FIELDS ^ set(fields))
        with pytest.raises(TypeError):
            fields["gamma"] = 0.5  # type: ignore[index]
    with pytest.raises(TypeError):
        PRESETS["rainbow"] = {}  # type: ignore[index]


def test_strong_dr_is_strong_trained_with_randomization() -> None:
    strong, paper = make_config("strong"), make_config("paper")
    assert make_config("strong_dr") == dataclasses.replace(strong, preset="strong_dr", randomization="train")
    assert strong.randomization == paper.randomization == ""
    with pytest.raises(ValueError, match="randomization must be '' or one of off, train, .*, got 'heavy'"):
        make_config("strong", randomization="heavy")


def test_strong_nature_is_strong_with_the_nature_encoder() -> None:
    strong = make_config("strong")
    assert make_config("strong_nature") == dataclasses.replace(strong, preset="strong_nature", encoder="nature")
    assert strong.encoder == "small"


def test_deploy_is_strong_nature_taught_by_the_planner_on_the_anywhere_layout() -> None:
    deploy, nature = make_config("deploy"), make_config("strong_nature")
    assert (deploy.encoder, deploy.frame_stack, deploy.layout) == ("nature", 4, "anywhere")
    assert (deploy.teacher, deploy.teacher_labels, deploy.teacher_labels_in_view) == ("planner", True, False)
    assert (deploy.teacher_mix, deploy.teacher_mix_episodes, deploy.demo_weight) == (0.5, 300, 3.0)
    assert (deploy.epsilon_start, deploy.epsilon_end) == (0.3, 0.05)
    assert (deploy.episodes_per_part, deploy.gamma, deploy.n_step) == (nature.episodes_per_part, nature.gamma, 3)


def test_no_experiment_is_named_after_a_preset() -> None:
    assert not set(EXPERIMENT_NAMES) & set(PRESETS)


def test_every_experiment_says_what_it_tested_and_how_it_came_out() -> None:
    assert len(EXPERIMENT_NAMES) >= 14
    for name in EXPERIMENT_NAMES:
        experiment = load_experiment(name, EXPERIMENTS)
        assert set(experiment.learner) == FIELDS, name  # complete, as presets
        assert experiment.tested and experiment.outcome and experiment.measured.startswith("2026-"), name
        assert "\n" not in experiment.outcome.strip()
        assert experiment.config().preset == name


def test_experiments_keep_the_configs_they_were_measured_with() -> None:
    strong = make_config("strong")
    nostall = config_named("strong_nostall")
    assert strong == dataclasses.replace(nostall, preset="strong", stall_penalty=2.0)
    for name, change in {"strong_augmented": {"augment_shift": 2}, "strong_slack": {"step_cost": 0.5},
                         "strong_nstep5": {"n_step": 5}, "strong_nostall_tf2": {"train_frequency": 2},
                         "strong_nostall_gamma08": {"gamma": 0.8},
                         "strong_validated": {"validation_episodes": 20, "validation_from_part": 4}}.items():
        assert config_named(name) == dataclasses.replace(nostall, preset=name, **change), name
    for name, change in {"paper_gamma099": {"gamma": 0.99}, "paper_gamma08": {"gamma": 0.8},
                         "paper_lr1e4": {"learning_rate": 1e-4}}.items():
        assert config_named(name) == dataclasses.replace(make_config("paper"), preset=name, **change), name
    for name, (frames, overlapped) in {"strong_gamma099": (2, True), "strong_stacked": (2, False),
                                       "strong_single": (1, False), "strong_4frames": (4, True)}.items():
        assert config_named(name) == dataclasses.replace(nostall, preset=name, gamma=0.99, frame_stack=frames,
                                                         async_update=overlapped), name


def plain(fields: Mapping[str, Any]) -> dict[str, tuple[type, Any]]:
    """Fields as YAML holds them (a tuple is a list), each with its type: 1 and 1.0 differ here."""
    values = {name: list(value) if isinstance(value, tuple) else value for name, value in fields.items()}
    return {name: (type(value), value) for name, value in values.items()}


def test_every_experiment_is_its_parent_with_its_changes() -> None:
    """The frozen learner is exactly the parent's fields with the changes applied, and every change
    is a field the parent holds otherwise."""
    for name in EXPERIMENT_NAMES:
        experiment = load_experiment(name, EXPERIMENTS)
        assert plain(experiment.derived(EXPERIMENTS)) == plain(experiment.learner), name
        parent = plain(learner_fields(experiment.parent, EXPERIMENTS))
        changes = plain(experiment.changes)
        assert changes and all(parent[field] != value for field, value in changes.items()), name


def test_every_experiment_descends_from_what_it_differs_least_from() -> None:
    """No preset or other experiment but its own children is nearer than its parent (in fields
    that differ), and its parents lead to a product preset."""
    fields = {name: plain(learner_fields(name, EXPERIMENTS)) for name in ALL_NAMES}
    parents = {name: load_experiment(name, EXPERIMENTS).parent for name in EXPERIMENT_NAMES}
    for name in EXPERIMENT_NAMES:
        experiment = load_experiment(name, EXPERIMENTS)
        distance = {other: sum(fields[name][f] != fields[other][f] for f in FIELDS) for other in ALL_NAMES
                    if other != name and parents.get(other) != name}
        nearest = min(distance.values())
        assert len(experiment.changes) == distance[experiment.parent] == nearest, (
            name, experiment.parent, sorted(other for other, d in distance.items() if d == nearest))
        lineage = [name]
        while lineage[-1] not in PRESETS:
            lineage.append(load_experiment(lineage[-1], EXPERIMENTS).parent)
            assert lineage.count(lineage[-1]) == 1, lineage


def test_learner_config_takes_an_experiment_by_name_or_path(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)  # names resolve against the package's experiments/, from anywhere
    assert learner_config(experiment="strong_slack", seed=3) == config_named("strong_slack", seed=3)
    assert learner_config("paper", experiment=str(EXPERIMENTS / "paper_gamma08.yaml")).gamma == 0.8
    assert learner_config("strong") == make_config("strong")
    with pytest.raises(FileNotFoundError, match="no experiment .*rainbow.yaml .*known in .*strong_slack"):
        learner_config(experiment="rainbow")
    orphan = tmp_path / "orphan.yaml"  # an experiment must say what it derives from
    orphan.write_text((EXPERIMENTS / "strong_slack.yaml").read_text().replace("parent: strong_nostall\n", ""))
    with pytest.raises(ValueError, match=r"lacks \['parent'\]"):
        learner_config(experiment=str(orphan))


@pytest.mark.parametrize("name", [*PRESETS, *EXPERIMENT_NAMES])
def test_a_checkpoint_of_every_kind_evaluates_and_resumes(name: str, tmp_path: Path) -> None:
    """Runs trained under any preset or experiment name: evaluation takes the checkpoint's own config,
    and a run resumes when started with the same configuration (a preset or -p experiment:=)."""
    small = dict(image_shape=image_shape_for(name, (20, 24, 3)), buffer_size=64, batch_size=8, learning_starts=8,
                 episodes_per_part=2, epsilon_decay_episodes=1, validation_episodes=0, async_update=False)
    config = config_named(name, **small)
    torch.manual_seed(0)
    learner = DQNLearner(config)
    path = tmp_path / CHECKPOINT_NAME
    save_checkpoint(path, {"learner": learner.state_dict(), "records": [], "next_episode": 1,
                           "validation_records": [], "validations": []})
    evaluated = learner_from_checkpoint(path, make_config("paper"))  # the fallback is never used
    assert evaluated.cfg == config
    assert all(torch.equal(a, b) for a, b in zip(evaluated.online.state_dict().values(),
                                                 learner.online.state_dict().values()))
    env = DirectEnv()
    try:
        runner = Runner(env, RunConfig(episodes=1, output_dir=tmp_path), config_named(name, **small),
                        log=lambda _line: None)
        runner.prepare()
        assert runner.next_episode == 1 and runner.learner.cfg == config
    finally:
        env.close()


if __name__ == "__main__":  # rewrite the snapshot after a deliberate change of a preset
    SNAPSHOT.write_text(HEADER.format(REGENERATE) + resolved())
