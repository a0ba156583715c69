#!/usr/bin/env python3
"""Start sim_node and agent_node as two processes, like a ROS 2 launch file without ``launch``.

    python launch_scripts/sar_launch.py train --output-dir runs/paper -p preset:=paper
    python launch_scripts/sar_launch.py eval  --output-dir runs/paper -p eval_episodes:=100
    python launch_scripts/sar_launch.py train --robots 2 --output-dir runs/two -p preset:=strong

With ``--robots N`` (N > 1) it starts N simulators, in namespaces /robot0 ... /robot{N-1}, without
/clock (one clock cannot come from N worlds), and one agent that steps them all (robots parameter).

Ctrl-C (SIGINT) or SIGTERM is forwarded to both nodes, which stop cleanly; the exit code is the
agent's (0 when its episodes are done), or non-zero if either node failed for good. A node that
dies is started again (``--max-restarts``, ``--respawn-delay``), as ROS launch's respawn: the agent
notices a lost simulator and runs the broken episode again, a restarted agent resumes from its
checkpoint. DDS is confined to this host unless ROS_AUTOMATIC_DISCOVERY_RANGE is already set
(see README).
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

BIN = Path(sys.executable).parent
STOP_GRACE_S = 10.0
INTERRUPTED = 130
FINAL_AGENT_CODES = (0, 2, INTERRUPTED)  # agent_node.EXIT_CODES: done, needs its user, interrupted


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


@dataclass
class Supervised:
    """One node's process, started again after ``delay`` when it dies, at most ``max_restarts`` times
    (as ROS launch's respawn, respawn_delay and respawn_max_retries)."""

    name: str
    argv: list[str]
    max_restarts: int
    delay: float
    process: subprocess.Popen | None = None
    restarts: int = 0
    restart_at: float | None = None

    def start(self) -> None:
        self.process, self.restart_at = subprocess.Popen(self.argv), None

    @property
    def running(self) -> bool:
        return self.process is not None and self.process.poll() is None

    def schedule_restart(self, code: int) -> bool:
        """After the process exited with ``code``: True if it will be started again."""
        if self.restarts >= self.max_restarts:
            return False
        self.restarts += 1
        self.restart_at = time.monotonic() + self.delay
        print(f"sar_launch: {self.name} exited with code {code}; starting it again in {self.delay:g} s "
              f"(restart {self.restarts} of {self.max_restarts})", file=sys.stderr, flush=True)
        return True

    def restart_if_due(self) -> None:
        if self.restart_at is not None and time.monotonic() >= self.restart_at:
            self.start()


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


def supervise(agent: Supervised, sims: list[Supervised], interrupted: Callable[[], bool]) -> int:
    """Runs both nodes until the agent is done; a node that dies is started again (the simulator
    whatever its exit code; the agent unless it exited 0, 130 or 2: done, interrupted, or a failure
    a restart cannot cure). A restarted agent resumes from its checkpoint."""
    agent.start()
    for sim in sims:
        sim.start()
    code: int | None = None
    while code is None:
        time.sleep(0.2)
        if interrupted():
            code = INTERRUPTED
            break
        for node in (*sims, agent):
            node.restart_if_due()
        if agent.restart_at is None and not agent.running:
            returned = agent.process.returncode
            if returned in FINAL_AGENT_CODES or not agent.schedule_restart(returned):
                code = returned
                if code not in (0, INTERRUPTED):
                    print(f"sar_launch: agent_node failed with code {code}", file=sys.stderr)
        for sim in sims:
            if sim.restart_at is None and not sim.running and not sim.schedule_restart(sim.process.returncode):
                print(f"sar_launch: {sim.name} exited with code {sim.process.returncode}, {sim.max_restarts} "
                      "restarts used up", file=sys.stderr)
                code = 1
    stop([node.process for node in (agent, *sims) if node.process is not None])
    return code


def new_launch_id() -> str:
    """A fresh launch id that ``-p launch_id:=...`` passes as a string: a bare hex string such as
    ``7824796288e4`` or ``123456789012`` would reach the node as a double or an integer (YAML rules)."""
    return f"launch-{uuid.uuid4().hex[:12]}"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("mode", choices=["train", "eval", "random", "baseline"])
    parser.add_argument("--output-dir", default="runs/default", help="the agent's run folder")
    parser.add_argument("-p", "--param", action="append", default=[], metavar="NAME:=VALUE",
                        help="an agent_node parameter (repeatable)")
    parser.add_argument("-s", "--sim-param", action="append", default=[], metavar="NAME:=VALUE",
                        help="a sim_node parameter (repeatable)")
    parser.add_argument("--max-restarts", type=int, default=5,
                        help="how often a node that died is started again (0: never; default 5 per node)")
    parser.add_argument("--respawn-delay", type=float, default=2.0, help="s before a dead node is started again")
    parser.add_argument("--robots", type=int, default=1,
                        help="simulators (robots) one agent steps together; > 1: namespaces /robot0 ...")
    args = parser.parse_args(argv)
    if args.robots < 1:
        parser.error("--robots must be at least 1")

    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    sim_parameters = parse_parameters(args.sim_param)
    agent_parameters = {"mode": args.mode, "output_dir": args.output_dir, "use_sim_time": "true",
                        **parse_parameters(args.param)}
    # The two nodes must agree on how the world is stepped. (Not on the image size: the agent
    # resizes any camera to its network's input.)
    for shared in ("control_period",):
        if shared in sim_parameters and shared not in agent_parameters:
            agent_parameters[shared] = sim_parameters[shared]
    if "mode" in sim_parameters:
        agent_parameters.setdefault("control_mode", sim_parameters["mode"])

    # One id per launch: an evaluation agent restarted under it resumes instead of starting over.
    agent_parameters.setdefault("launch_id", new_launch_id())
    namespaces = [f"/robot{index}" for index in range(args.robots)] if args.robots > 1 else []
    if namespaces:
        sim_parameters.setdefault("publish_clock", "false")
        agent_parameters.setdefault("robots", ",".join(namespaces))
        agent_parameters["use_sim_time"] = "false"  # no /clock: each robot's time is its observation stamps
    sims = [Supervised(f"sim_node {ns}" if ns else "sim_node",
                       [str(BIN / "sim_node"), *ros_args(sim_parameters), *(["-r", f"__ns:={ns}"] if ns else [])],
                       args.max_restarts, args.respawn_delay) for ns in namespaces or [""]]
    agent = Supervised("agent_node", [str(BIN / "agent_node"), *ros_args(agent_parameters)], args.max_restarts,
                       args.respawn_delay)
    signals: list[int] = []
    signal.signal(signal.SIGINT, lambda signum, _frame: signals.append(signum))
    signal.signal(signal.SIGTERM, lambda signum, _frame: signals.append(signum))
    code = supervise(agent, sims, lambda: bool(signals))
    if code == INTERRUPTED and signals:
        print("sar_launch: interrupted; both nodes stopped", file=sys.stderr)
    return code


if __name__ == "__main__":
    sys.exit(main())
