"""sar node graph for a full ROS 2 install (colcon build; ros2 launch sar_agent train.launch.py).

    ros2 launch sar_agent train.launch.py preset:=strong output_dir:=runs/strong
    ros2 launch sar_agent train.launch.py preset:=strong robots:=3     # /robot0 ... /robot2, one agent

The robots are generated from the ``robots`` argument: one simulator in the root namespace on
/clock and an agent on its sim time, or N simulators in the namespaces /robot0 ... /robot{N-1},
none on /clock (one clock cannot come from N worlds), and one agent that steps them all. The same
graph without ``launch``: launch_scripts/sar_launch.py.

The graph is data (``ARGUMENTS``, ``sim_nodes``, ``agent_node``), so tests read it where ``launch``
is not installed; only ``generate_launch_description`` and ``launch_setup`` import it.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import yaml

from sar_msgs_py import names

# name: (default, description). A launch argument is a string; the agent gets it typed as YAML reads it.
ARGUMENTS: Mapping[str, tuple[str, str]] = {
    "mode": ("train", "train | eval | random"),
    "preset": ("paper", "paper | strong | strong_nature (strong with the NatureCNN encoder) | "
                        "strong_dr (strong trained with domain randomization) | "
                        "deploy (taught by a planner to look for the victim anywhere)"),
    "episodes": ("400", "training episodes"),
    "eval_episodes": ("40", "episodes of eval and random"),
    "output_dir": ("runs/default", "the agent's run folder"),
    "seed": ("0", "the run's seed"),
    "robots": ("1", "simulators one agent steps together; more than 1: namespaces /robot0 ..., no /clock"),
}
# The arguments that reach the agent as parameters of the same name (robots becomes its namespaces).
AGENT_ARGUMENTS = ("mode", "preset", "episodes", "eval_episodes", "output_dir", "seed")
# DDS stays on this host; widen it for a real robot (see README).
ENVIRONMENT: Mapping[str, str] = {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
# A simulator that dies is started again (at most 5 times); the agent notices it lost the world,
# waits for it and runs the broken episode again from its start (with several robots: the round).
SIM_RESPAWN: Mapping[str, Any] = {"respawn": True, "respawn_delay": 2.0, "respawn_max_retries": 5}


@dataclass(frozen=True)
class NodeSpec:
    """One node of the graph: its executable, the parameter file it loads from its package's share
    directory (``config/<file>``), the parameters set over that file, and its namespace."""

    package: str
    executable: str
    name: str
    parameter_file: str
    parameters: Mapping[str, Any] = field(default_factory=dict)
    namespace: str = ""


def robot_namespaces(robots: int) -> list[str]:
    """robot0 ... robot{N-1} for several robots; none (the root namespace) for one."""
    if robots < 1:
        raise ValueError(f"robots must be at least 1, got {robots}")
    return [f"robot{index}" for index in range(robots)] if robots > 1 else []


def sim_nodes(robots: int) -> list[NodeSpec]:
    """One simulator per robot; several are each off /clock, which N worlds cannot share."""
    namespaces = robot_namespaces(robots)
    parameters = {"publish_clock": False} if namespaces else {}
    return [NodeSpec("sar_sim", "sim_node", names.SIM_NODE_NAME, "sim.yaml", parameters, namespace)
            for namespace in namespaces or [""]]


def typed(value: str) -> Any:
    """A launch argument as a parameter value, by YAML's rules as ``-p NAME:=VALUE`` ('' stays '')."""
    parsed = yaml.safe_load(value)
    return "" if parsed is None else parsed


def agent_node(arguments: Mapping[str, str]) -> NodeSpec:
    """The agent, stepping every robot: on the simulator's /clock for one, on each robot's
    observation stamps for several (no /clock)."""
    namespaces = robot_namespaces(int(arguments["robots"]))
    parameters = {name: typed(arguments[name]) for name in AGENT_ARGUMENTS}
    parameters.update(robots=",".join(f"/{namespace}" for namespace in namespaces), use_sim_time=not namespaces)
    return NodeSpec("sar_agent", "agent_node", names.AGENT_NODE_NAME, "agent.yaml", parameters)


def launch_setup(context: Any) -> list[Any]:
    """The nodes for the arguments given (an OpaqueFunction: the number of robots is known only at launch)."""
    from ament_index_python.packages import get_package_share_directory
    from launch.actions import Shutdown
    from launch.substitutions import LaunchConfiguration
    from launch_ros.actions import Node

    def node(spec: NodeSpec, **options: Any) -> Node:
        parameter_file = f"{get_package_share_directory(spec.package)}/config/{spec.parameter_file}"
        return Node(package=spec.package, executable=spec.executable, name=spec.name,
                    namespace=spec.namespace or None, output="screen",
                    parameters=[parameter_file, dict(spec.parameters)], **options)

    arguments = {name: LaunchConfiguration(name).perform(context) for name in ARGUMENTS}
    sims = [node(spec, **SIM_RESPAWN) for spec in sim_nodes(int(arguments["robots"]))]
    # launch restarts a node whatever its exit code, a finished agent too, so the agent ends the
    # launch instead: started again, it resumes from its checkpoint. (sar_launch.py restarts an
    # agent that failed, and only then.)
    return [*sims, node(agent_node(arguments), on_exit=Shutdown())]


def generate_launch_description() -> Any:
    from launch import LaunchDescription
    from launch.actions import DeclareLaunchArgument, OpaqueFunction, SetEnvironmentVariable

    return LaunchDescription([
        *(DeclareLaunchArgument(name, default_value=default, description=description)
          for name, (default, description) in ARGUMENTS.items()),
        *(SetEnvironmentVariable(name, value) for name, value in ENVIRONMENT.items()),
        OpaqueFunction(function=launch_setup),
    ])
