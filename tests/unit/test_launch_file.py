"""sar_agent/launch/train.launch.py read as data, without ``launch``: the robots it generates and the
parameters it passes, each declared by its node with the type it is declared with. (Its files and
executables against an install and running nodes: tests/integration/test_agent_graph.py.)"""

from __future__ import annotations

import ast

import pytest

from sar_agent.agent_node import PARAMETERS as AGENT_PARAMETERS
from sar_msgs_py import names
from sar_sim.sim_node import PARAMETERS as SIM_PARAMETERS

from scripts import LAUNCH_FILE, REPO, load_launch_file

launch_file = load_launch_file()
DEFAULTS = {name: default for name, (default, _description) in launch_file.ARGUMENTS.items()}
# Each node's parameters and their defaults: its own table, and use_sim_time, which every rclpy node declares.
DECLARED = {names.SIM_NODE_NAME: {spec.name: spec.default for spec in SIM_PARAMETERS} | {"use_sim_time": False},
            names.AGENT_NODE_NAME: {spec.name: spec.default for spec in AGENT_PARAMETERS} | {"use_sim_time": False}}


def graph(robots: int) -> list:
    return [*launch_file.sim_nodes(robots), launch_file.agent_node({**DEFAULTS, "robots": str(robots)})]


def test_the_file_reads_without_launch_which_only_its_launch_functions_import() -> None:
    top_level: set[str] = set()
    for node in ast.parse(LAUNCH_FILE.read_text()).body:
        if isinstance(node, ast.Import):
            top_level |= {alias.name.split(".")[0] for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            top_level.add(node.module.split(".")[0])
    assert top_level == {"__future__", "collections", "dataclasses", "typing", "yaml", "sar_msgs_py"}, top_level
    assert callable(launch_file.generate_launch_description) and callable(launch_file.launch_setup)


def test_one_robot_is_one_simulator_on_clock_and_an_agent_on_sim_time() -> None:
    (sim,) = launch_file.sim_nodes(1)
    assert (sim.package, sim.executable, sim.name, sim.namespace) == ("sar_sim", "sim_node", names.SIM_NODE_NAME, "")
    assert dict(sim.parameters) == {}
    agent = launch_file.agent_node(DEFAULTS)
    assert (agent.package, agent.executable, agent.name, agent.namespace) == \
        ("sar_agent", "agent_node", names.AGENT_NODE_NAME, "")
    assert dict(agent.parameters) == {"mode": "train", "preset": "paper", "episodes": 400, "eval_episodes": 40,
                                      "output_dir": "runs/default", "seed": 0, "robots": "", "use_sim_time": True}


@pytest.mark.parametrize("robots", [2, 3, 7])
def test_several_robots_are_generated_one_namespace_each_off_clock(robots: int) -> None:
    sims = launch_file.sim_nodes(robots)
    assert [sim.namespace for sim in sims] == [f"robot{k}" for k in range(robots)]
    assert all(dict(sim.parameters) == {"publish_clock": False} and sim.parameter_file == "sim.yaml" for sim in sims)
    agent = launch_file.agent_node({**DEFAULTS, "robots": str(robots)})
    assert agent.parameters["robots"] == ",".join(f"/robot{k}" for k in range(robots))
    assert agent.parameters["use_sim_time"] is False  # no /clock: each robot's time is its observation stamps
    with pytest.raises(ValueError, match="robots must be at least 1, got 0"):
        launch_file.sim_nodes(0)


@pytest.mark.parametrize("robots", [1, 3])
def test_every_parameter_passed_is_declared_by_its_node_with_that_type(robots: int) -> None:
    for node in graph(robots):
        assert (REPO / node.package / "config" / node.parameter_file).is_file(), node
        declared = DECLARED[node.name]
        for name, value in node.parameters.items():
            assert name in declared, f"{node.name} declares no parameter {name}"
            assert type(value) is type(declared[name]), (node.name, name, value, declared[name])


def test_launch_arguments_reach_the_agent_typed_as_yaml_reads_them() -> None:
    given = {**DEFAULTS, "mode": "eval", "episodes": "12", "output_dir": "runs/x", "seed": "3", "preset": "strong"}
    parameters = launch_file.agent_node(given).parameters
    assert {k: parameters[k] for k in ("mode", "episodes", "output_dir", "seed", "preset")} == \
        {"mode": "eval", "episodes": 12, "output_dir": "runs/x", "seed": 3, "preset": "strong"}
    assert set(launch_file.AGENT_ARGUMENTS) | {"robots"} == set(launch_file.ARGUMENTS)
    assert dict(launch_file.ENVIRONMENT) == {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
