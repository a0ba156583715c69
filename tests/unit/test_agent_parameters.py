"""agent_node's parameters as plain values: what each becomes in the run, env and learner configs,
the bags and the robots (no node; the declared node: tests/integration/test_agent_graph.py)."""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import pytest

from sar_agent.agent_parameters import LEARNER_OVERRIDES, PARAMETERS, AgentSettings, agent_settings, learner_overrides
from sar_agent.bag import RecordPolicy
from sar_agent.parameter_lists import robot_list
from sar_agent.presets import learner_config
from sar_agent.profiles import profile
from sar_agent.ros_env import RosEnvConfig
from sar_agent.trainer import RunConfig
from sar_sim.randomization import SHIFTS


def declared(robot_profile: str = "sar_sim", **given: Any) -> dict[str, Any]:
    """What the node declares without a -p (the profile's defaults over the table's), then ``given``."""
    robot = profile(robot_profile)
    values = {spec.name: robot.get(spec.name, spec.default) for spec in PARAMETERS[1:]}
    unknown = set(given) - set(values)
    assert not unknown, unknown
    return {**values, **given}


def unset_learner(**given: Any) -> dict[str, Any]:
    return {**{spec.name: spec.default for spec in LEARNER_OVERRIDES}, **given}


def settings(robot_profile: str = "sar_sim", learner: Mapping[str, Any] | None = None, **given: Any) -> AgentSettings:
    return agent_settings(robot_profile, declared(robot_profile, **given), unset_learner(**(learner or {})))


class Reads(Mapping[str, Any]):
    """A mapping that notes which keys were read."""

    def __init__(self, values: dict[str, Any]) -> None:
        self.values, self.read = values, set()

    def __getitem__(self, key: str) -> Any:
        self.read.add(key)
        return self.values[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self.values)

    def __len__(self) -> int:
        return len(self.values)


def test_the_tables_name_each_parameter_once_robot_profile_first() -> None:
    every = [spec.name for spec in (*PARAMETERS, *LEARNER_OVERRIDES)]
    assert len(set(every)) == len(every)
    assert PARAMETERS[0].name == "robot_profile"


def test_every_declared_parameter_is_read() -> None:
    values, learner = Reads(declared()), Reads(unset_learner())
    agent_settings("sar_sim", values, learner)
    assert values.read == {spec.name for spec in PARAMETERS[1:]}
    assert learner.read == {spec.name for spec in LEARNER_OVERRIDES}


def test_the_defaults_are_one_training_run_of_the_paper_preset_on_the_simulator() -> None:
    got = settings()
    assert got.runs == [RunConfig()]
    assert got.env == RosEnvConfig()  # sar_sim's profile is RosEnvConfig's defaults
    assert got.overrides == {"preset": "paper", "seed": RunConfig().seed, "image_shape": (39, 52, 3),
                             "episodes_per_part": 50, "epsilon_decay_episodes": 25}
    assert (got.robot_profile, got.robot_namespaces, got.on_record_error) == ("sar_sim", [], "continue")
    assert got.record_policy == RecordPolicy(mode="light", frames_every=25)
    assert got.bag_folder == Path("bags/default/train")
    learner_config(**got.overrides)  # the keywords the learner's config takes


def test_a_robot_profile_sets_the_env_defaults_and_a_parameter_still_wins() -> None:
    env = settings("webots_epuck").env
    assert (env.mode, env.reset_mode, env.image_topic, env.command_type) == ("realtime", "manual",
                                                                             "/camera/image_color", "twist_stamped")
    assert settings("webots_epuck", odom_topic="/mocap/odom").env.odom_topic == "/mocap/odom"


def test_learner_fields_reach_the_learner_only_when_set() -> None:
    assert learner_overrides(unset_learner()) == {}
    assert learner_overrides(unset_learner(gamma=0.8, learning_starts=0)) == {"gamma": 0.8, "learning_starts": 0}
    got = settings(learner={"gamma": 0.8}, preset="strong", experiment="some_experiment")
    assert {k: got.overrides[k] for k in ("preset", "experiment", "gamma")} == {
        "preset": "strong", "experiment": "some_experiment", "gamma": 0.8}


def test_a_training_layout_is_the_learners_and_evaluation_layouts_are_runs() -> None:
    training = settings(layout="swapped")
    assert training.overrides["layout"] == "swapped" and [run.layout for run in training.runs] == [""]
    evaluation = settings(mode="eval", layout="all", shift="nominal,grey_walls")
    assert [(run.layout, run.shift) for run in evaluation.runs] == [
        ("", ""), ("", "grey_walls"), ("swapped", ""), ("swapped", "grey_walls"), ("anywhere", ""),
        ("anywhere", "grey_walls")]
    assert "layout" not in evaluation.overrides


def test_several_evaluations_share_one_bag_folder() -> None:
    one = settings(mode="eval", eval_episodes=40)
    assert len(one.runs) == 1 and one.bag_folder == Path("bags/default/eval_40")
    every_shift = settings(mode="eval", eval_episodes=40, shift="all", output_dir="runs/strong")
    assert [run.shift for run in every_shift.runs] == ["", *SHIFTS]
    assert every_shift.bag_folder == Path("bags/strong/eval_40_shifts")
    assert settings(bag_dir="/data/bags").bag_folder == Path("/data/bags")


def test_record_off_arrives_as_yaml_false() -> None:
    assert settings(record=False).record_policy.mode == "off"
    assert settings(record="all", frames_every=5).record_policy == RecordPolicy(mode="all", frames_every=5)


def test_values_no_config_takes_are_refused() -> None:
    with pytest.raises(ValueError, match="on_record_error must be continue or stop, got 'retry'"):
        settings(on_record_error="retry")
    with pytest.raises(ValueError, match="shift must be"):
        settings(mode="eval", shift="fog")
    with pytest.raises(ValueError, match="robots must not repeat a namespace"):
        settings(robots="/robot0,robot0")
    with pytest.raises(ValueError):
        settings(control_mode="sometimes")


def test_robots_are_absolute_namespaces_from_a_list_or_text() -> None:
    assert robot_list("") == [] and robot_list([]) == []
    assert robot_list("robot0, /robot1/") == ["/robot0", "/robot1"] == robot_list(["robot0", "/robot1"])
    assert settings(robots="/robot0,/robot1").robot_namespaces == ["/robot0", "/robot1"]
