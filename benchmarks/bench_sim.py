"""Simulator throughput: the pure core vs lockstep through ROS 2, side by side in one run.

Prints core world steps/s (physics + render at defaults), lockstep steps/s seen by a client in a
separate process (sim_node as a real process, the client here), and their ratio.

Both sides drive the same arenas with the same action sequence (physics cost depends on contacts,
so different arenas alone move the figure by 20 %), and they alternate in rounds so that a slow
patch of this shared machine hits both: the ratio printed is the median of the per-round ratios.
The client does what RosEnv does each step: publish a Twist, then take image_raw, odom and
victim_pose (with the same stamp) through a SubscriptionWaiter, polling for up to RosEnv's
observation_poll_period before it blocks (sim_node polls for commands likewise).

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
from typing import Any

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("ROS_DOMAIN_ID", str(150 + os.getpid() % 50))

from sar_agent.ros_env import RosEnvConfig  # noqa: E402
from sar_msgs_py.epuck import WheelSpeeds  # noqa: E402
from sar_sim.arena import generate_arena  # noqa: E402
from sar_sim.config import SimConfig  # noqa: E402
from sar_sim.world import World  # noqa: E402

# A mix of the agent's actions (forward, arcs, turns) so contacts and turns are exercised.
ACTIONS = (WheelSpeeds(6.28, 6.28), WheelSpeeds(3.14, 6.28), WheelSpeeds(6.28, 3.14),
           WheelSpeeds(-1.57, 1.57), WheelSpeeds(1.57, -1.57))
EPISODE_LENGTH = 200
SEED = 0


def action_at(step: int) -> WheelSpeeds:
    return ACTIONS[(step // 3) % len(ACTIONS)]


def core_steps_per_second(steps: int) -> tuple[float, float]:
    """(steps per wall second, steps per CPU second): the second does not depend on other load."""
    config = SimConfig()
    world = World(config)
    start, start_cpu = time.perf_counter(), time.process_time()
    for i in range(steps):
        if i % EPISODE_LENGTH == 0:
            world.reset(generate_arena(config.arena, SEED, i // EPISODE_LENGTH))
        world.step(action_at(i))
        world.render()
    elapsed, cpu = time.perf_counter() - start, time.process_time() - start_cpu
    world.close()
    return steps / elapsed, steps / cpu


class LockstepClient:
    """A separate-process client of a real sim_node, stepping it the way RosEnv does."""

    def __init__(self, sim_cpus: set[int] | None = None, client_poll: float = 0.0,
                 sim_poll: float | None = None) -> None:
        import rclpy
        from geometry_msgs.msg import PoseStamped, Twist
        from nav_msgs.msg import Odometry
        from rcl_interfaces.srv import SetParameters
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from rclpy.parameter import Parameter
        from sensor_msgs.msg import Image
        from std_srvs.srv import Trigger

        from sar_msgs_py import names, qos
        from sar_msgs_py.conversions import time_to_nanoseconds, wheel_speeds_to_twist
        from sar_msgs_py.waiting import SubscriptionWaiter, WaiterOnlyGroup

        self._rclpy, self._Parameter, self._Trigger = rclpy, Parameter, Trigger
        self._SetParameters = SetParameters
        self._stamp_ns = time_to_nanoseconds
        self._poll_period = client_poll
        command = [str(Path(sys.executable).parent / "sim_node")]
        if sim_poll is not None:
            command += ["--ros-args", "-p", f"command_poll_period:={sim_poll}"]
        self.sim = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        if sim_cpus:
            os.sched_setaffinity(self.sim.pid, sim_cpus)  # before rclpy starts its threads there
        rclpy.init()
        self.node = Node("bench_client")
        self._latest: dict[str, int] = {}
        group = WaiterOnlyGroup()
        subscriptions = [self.node.create_subscription(kind, topic, self._receiver(topic), qos.SENSOR_QOS,
                                                       callback_group=group)
                         for kind, topic in ((Image, names.TOPIC_IMAGE), (Odometry, names.TOPIC_ODOM),
                                             (PoseStamped, names.TOPIC_VICTIM_POSE))]
        self._waiter = SubscriptionWaiter(self.node.context, subscriptions)
        self._command_pub = self.node.create_publisher(Twist, names.TOPIC_CMD_VEL, qos.COMMAND_QOS)
        self._reset = self.node.create_client(Trigger, names.SERVICE_RESET)
        self._set_parameters = self.node.create_client(SetParameters, f"{names.SIM_NODE_NAME}/set_parameters")
        self._twists = {a: wheel_speeds_to_twist(a) for a in ACTIONS}
        # Service responses only: observations never go through this executor.
        self._executor = SingleThreadedExecutor()
        self._executor.add_node(self.node)
        threading.Thread(target=self._executor.spin, daemon=True).start()
        if not self._reset.wait_for_service(timeout_sec=30.0):
            raise RuntimeError("sim_node did not come up")
        while self._command_pub.get_subscription_count() == 0:
            time.sleep(0.01)

    def _receiver(self, topic: str) -> Any:
        def receive(msg: Any) -> None:
            self._latest[topic] = self._stamp_ns(msg.header.stamp)
        return receive

    def _wait_for_observation(self, after_ns: int) -> int:
        start = time.monotonic()
        deadline, poll_end = start + 5.0, start + self._poll_period
        while len(self._latest) < 3 or min(self._latest.values()) <= after_ns \
                or len(set(self._latest.values())) != 1:
            now = time.monotonic()
            if now > deadline:
                raise RuntimeError(f"no complete observation after stamp {after_ns} within 5 s")
            self._waiter.spin_once(0.1, max(0.0, poll_end - now))
        return min(self._latest.values())

    def _call(self, client: Any, request: Any) -> Any:
        future = client.call_async(request)
        while not future.done():
            time.sleep(0.0005)
        return future.result()

    def _reset_to(self, arena_index: int, after_ns: int) -> int:
        parameters = [self._Parameter("seed", value=SEED).to_parameter_msg(),
                      self._Parameter("arena_index", value=arena_index).to_parameter_msg()]
        self._call(self._set_parameters, self._SetParameters.Request(parameters=parameters))
        self._call(self._reset, self._Trigger.Request())
        return self._wait_for_observation(after_ns)

    def steps_per_second(self, steps: int) -> float:
        stamp = max(self._latest.values(), default=-1)
        start = time.perf_counter()
        for i in range(steps):
            if i % EPISODE_LENGTH == 0:
                stamp = self._reset_to(i // EPISODE_LENGTH, stamp)
            self._command_pub.publish(self._twists[action_at(i)])
            stamp = self._wait_for_observation(stamp)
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
