#!/usr/bin/env python3
"""Start sim_node and agent_node as two processes, like a ROS 2 launch file without ``launch``.

    python launch_scripts/sar_launch.py train --output-dir runs/paper -p preset:=paper
    python launch_scripts/sar_launch.py eval  --output-dir runs/paper -p eval_episodes:=100

Ctrl-C (SIGINT) or SIGTERM is forwarded to both nodes, which stop cleanly; the exit code is the
agent's (0 when its episodes are done), or non-zero if either node failed. DDS is confined to
this host unless ROS_AUTOMATIC_DISCOVERY_RANGE is already set (see README).
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

BIN = Path(sys.executable).parent
EXPERIMENTS = Path(__file__).resolve().parent / "experiments"
STOP_GRACE_S = 10.0


def ros_args(parameters: dict[str, str]) -> list[str]:
    args = ["--ros-args"]
    for name, value in parameters.items():
        args += ["-p", f"{name}:={value}"]
    return args


def parse_parameters(items: list[str]) -> dict[str, str]:
    parameters = {}
    for item in items:
        name, sep, value = item.partition(":=")
        if not sep or not name:
            raise SystemExit(f"bad parameter '{item}': use name:=value")
        parameters[name] = value
    return parameters


def stop(processes: list[subprocess.Popen]) -> None:
    for process in processes:
        if process.poll() is None:
            process.send_signal(signal.SIGINT)
    deadline = time.monotonic() + STOP_GRACE_S
    for process in processes:
        try:
            process.wait(max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("mode", choices=["train", "eval", "random"])
    parser.add_argument("--output-dir", default="runs/default", help="the agent's run folder")
    parser.add_argument("-p", "--param", action="append", default=[], metavar="NAME:=VALUE",
                        help="an agent_node parameter (repeatable)")
    parser.add_argument("-s", "--sim-param", action="append", default=[], metavar="NAME:=VALUE",
                        help="a sim_node parameter (repeatable)")
    args = parser.parse_args(argv)

    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    sim_parameters = parse_parameters(args.sim_param)
    agent_parameters = {"mode": args.mode, "output_dir": args.output_dir, "use_sim_time": "true",
                        **parse_parameters(args.param)}
    experiment = agent_parameters.get("experiment", "")
    if experiment and not experiment.endswith((".yaml", ".yml")):  # a registered name: the agent gets its file
        agent_parameters["experiment"] = str(EXPERIMENTS / f"{experiment}.yaml")
    # The two nodes must agree on how the world is stepped. (Not on the image size: the agent
    # resizes any camera to its network's input.)
    for shared in ("control_period",):
        if shared in sim_parameters and shared not in agent_parameters:
            agent_parameters[shared] = sim_parameters[shared]
    if "mode" in sim_parameters:
        agent_parameters.setdefault("control_mode", sim_parameters["mode"])

    sim = subprocess.Popen([str(BIN / "sim_node"), *ros_args(sim_parameters)])
    agent = subprocess.Popen([str(BIN / "agent_node"), *ros_args(agent_parameters)])
    processes = [agent, sim]
    interrupted = False

    def on_signal(signum: int, _frame: object) -> None:
        nonlocal interrupted
        interrupted = True

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    while not interrupted and agent.poll() is None and sim.poll() is None:
        time.sleep(0.2)
    sim_died = sim.poll() is not None and agent.poll() is None
    stop(processes)
    if interrupted:
        print("sar_launch: interrupted; both nodes stopped", file=sys.stderr)
        return 130
    if sim_died:
        print(f"sar_launch: sim_node exited early with code {sim.returncode}", file=sys.stderr)
        return 1
    if agent.returncode != 0:
        print(f"sar_launch: agent_node failed with code {agent.returncode}", file=sys.stderr)
    return agent.returncode


if __name__ == "__main__":
    sys.exit(main())
