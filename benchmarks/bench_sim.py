"""Simulator throughput: the pure core vs lockstep through ROS 2, side by side in one run.

Prints core world steps/s (physics + render at defaults), lockstep steps/s seen by a client in a
separate process (sim_node as a real process, the client here), and their ratio.

Both sides drive the same arenas with the same action sequence (physics cost depends on contacts,
so different arenas alone move the figure by 20 %), and they alternate in rounds so that a slow
patch of this shared machine hits both: the ratio printed is the median of the per-round ratios.
The client is a RosEnv, as the agent uses it: each step publishes a Twist, then takes image_raw,
odom and victim_pose of the next stamp (polling for up to observation_poll_period before it
blocks; sim_node polls for commands likewise), converts them and updates the task.

    make benchmark            # or: .venv/bin/python benchmarks/bench_sim.py --steps 600 --rounds 5
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import threading
import time
from pathlib import Path

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("ROS_DOMAIN_ID", str(150 + os.getpid() % 50))

from sar_agent.ros_env import RosEnvConfig  # noqa: E402
from sar_agent.task import ACTIONS  # noqa: E402
from sar_sim.arena import generate_arena  # noqa: E402
from sar_sim.config import SimConfig  # noqa: E402
from sar_sim.world import World  # noqa: E402

EPISODE_LENGTH = 200
SEED = 0


def action_at(step: int) -> int:
    """The agent's actions in turn, three steps each (forward, arcs, turns: contacts and turning)."""
    return (step // 3) % len(ACTIONS)


def core_steps_per_second(steps: int) -> tuple[float, float]:
    """(steps per wall second, steps per CPU second): the second does not depend on other load."""
    config = SimConfig()
    world = World(config)
    start, start_cpu = time.perf_counter(), time.process_time()
    for i in range(steps):
        if i % EPISODE_LENGTH == 0:
            world.reset(generate_arena(config.arena, SEED, i // EPISODE_LENGTH))
        world.step(ACTIONS[action_at(i)].wheels)
        world.render()
    elapsed, cpu = time.perf_counter() - start, time.process_time() - start_cpu
    world.close()
    return steps / elapsed, steps / cpu


class LockstepClient:
    """A real ``RosEnv`` in this process stepping a real sim_node process: what the agent gets per step."""

    def __init__(self, sim_cpus: set[int] | None = None, client_poll: float = 0.0,
                 sim_poll: float | None = None) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node

        from sar_agent.ros_env import RosEnv

        self._rclpy = rclpy
        command = [str(Path(sys.executable).parent / "sim_node")]
        if sim_poll is not None:
            command += ["--ros-args", "-p", f"command_poll_period:={sim_poll}"]
        self.sim = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        if sim_cpus:
            os.sched_setaffinity(self.sim.pid, sim_cpus)  # before rclpy starts its threads there
        rclpy.init()
        self.node = Node("bench_client")
        self.env = RosEnv(self.node, RosEnvConfig(observation_poll_period=client_poll))
        # RosEnv's service calls need the node spun elsewhere; observations never go through it.
        self._executor = SingleThreadedExecutor()
        self._executor.add_node(self.node)
        threading.Thread(target=self._executor.spin, daemon=True).start()

    def steps_per_second(self, steps: int) -> float:
        start = time.perf_counter()
        for i in range(steps):
            if i % EPISODE_LENGTH == 0:
                # No step limit: episodes end here, every EPISODE_LENGTH steps, as on the core side.
                self.env.reset(options={"arena_seed": SEED, "arena_index": i // EPISODE_LENGTH,
                                        "max_steps": 10**9})
            self.env.step(action_at(i))  # SimulatorLost if sim_node sends no observation in time
        return steps / (time.perf_counter() - start)

    def close(self) -> None:
        self._executor.shutdown()
        self.node.destroy_node()
        self._rclpy.shutdown()
        self.sim.terminate()
        self.sim.wait(10)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=400, help="steps per round and side")
    parser.add_argument("--rounds", type=int, default=9)
    parser.add_argument("--pin", action="store_true",
                        help="sim_node on CPU 0, this process (client and core) on CPU 1")
    parser.add_argument("--client-poll", type=float, default=RosEnvConfig().observation_poll_period,
                        help="s the client polls for an observation before blocking (RosEnv's default)")
    parser.add_argument("--sim-poll", type=float, default=None,
                        help="sim_node's command_poll_period (default: the node's own)")
    args = parser.parse_args()
    sim_cpus = None
    if args.pin:
        sim_cpus = {0}
        os.sched_setaffinity(0, {1})
    client = LockstepClient(sim_cpus, args.client_poll, args.sim_poll)
    cores, core_cpus, ross, ratios = [], [], [], []
    try:
        client.steps_per_second(EPISODE_LENGTH)  # warm-up: DDS discovery, caches
        for round_index in range(args.rounds):
            core, core_cpu = core_steps_per_second(args.steps)
            ros = client.steps_per_second(args.steps)
            cores.append(core), core_cpus.append(core_cpu), ross.append(ros), ratios.append(ros / core)
            print(f"round {round_index + 1}: core {core:6.1f}  ROS {ros:6.1f}  ratio {ros / core:.3f}", flush=True)
    finally:
        client.close()
    sim_poll = "default" if args.sim_poll is None else f"{args.sim_poll} s"
    print(f"load average (1 min) during the run: {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores"
          + (", sim_node pinned to CPU 0, client and core to CPU 1" if args.pin else "")
          + f"; polling: client {args.client_poll} s, sim_node {sim_poll}")
    quartiles = statistics.quantiles(ratios, n=4) if len(ratios) > 1 else ratios * 3
    print(f"core world steps per CPU second (one core):      {statistics.median(core_cpus):8.1f}   target >= 200")
    print(f"core world steps/s (physics + render, defaults): {statistics.median(cores):8.1f}")
    print(f"ROS lockstep steps/s (separate client process):  {statistics.median(ross):8.1f}")
    print(f"ratio ROS / core (median of {args.rounds} rounds):          {statistics.median(ratios):8.3f}"
          f"   target >= 0.85   (quartiles {quartiles[0]:.3f}-{quartiles[2]:.3f})")


if __name__ == "__main__":
    main()
