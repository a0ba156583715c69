"""Simulator throughput: the pure core vs lockstep through ROS 2, side by side in one run.

Prints core world steps/s (physics + render at defaults), lockstep steps/s seen by a client in a
separate process (sim_node as a real process, the client here), and their ratio.

    make benchmark            # or: .venv/bin/python benchmarks/bench_sim.py --steps 1000
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("ROS_DOMAIN_ID", str(150 + os.getpid() % 50))

from sar_msgs_py.epuck import WheelSpeeds  # noqa: E402
from sar_sim.arena import generate_arena  # noqa: E402
from sar_sim.config import SimConfig  # noqa: E402
from sar_sim.world import World  # noqa: E402

# A mix of the agent's actions (forward, arcs, turns) so contacts and turns are exercised.
ACTIONS = (WheelSpeeds(6.28, 6.28), WheelSpeeds(3.14, 6.28), WheelSpeeds(6.28, 3.14),
           WheelSpeeds(-1.57, 1.57), WheelSpeeds(1.57, -1.57))


def core_steps_per_second(steps: int, episode_length: int = 200) -> tuple[float, float]:
    """(steps per wall second, steps per CPU second): the second does not depend on other load."""
    config = SimConfig()
    world = World(config)
    start, start_cpu = time.perf_counter(), time.process_time()
    for i in range(steps):
        if i % episode_length == 0:
            world.reset(generate_arena(config.arena, 0, i // episode_length))
        world.step(ACTIONS[(i // 3) % len(ACTIONS)])
        world.render()
    elapsed, cpu = time.perf_counter() - start, time.process_time() - start_cpu
    world.close()
    return steps / elapsed, steps / cpu


def ros_steps_per_second(steps: int, episode_length: int = 200) -> float:
    import rclpy
    from geometry_msgs.msg import Twist
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from sensor_msgs.msg import Image
    from std_srvs.srv import Trigger

    from sar_msgs_py import names, qos
    from sar_msgs_py.conversions import wheel_speeds_to_twist

    sim = subprocess.Popen([str(Path(sys.executable).parent / "sim_node")], stdout=subprocess.DEVNULL,
                           stderr=subprocess.DEVNULL)
    rclpy.init()
    node = Node("bench_client")
    received = threading.Event()
    node.create_subscription(Image, names.TOPIC_IMAGE, lambda _msg: received.set(), qos.SENSOR_QOS)
    command_pub = node.create_publisher(Twist, names.TOPIC_CMD_VEL, qos.COMMAND_QOS)
    reset = node.create_client(Trigger, names.SERVICE_RESET)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    try:
        if not reset.wait_for_service(timeout_sec=30.0):
            raise RuntimeError("sim_node did not come up")
        while command_pub.get_subscription_count() == 0:
            time.sleep(0.01)
        twists = [wheel_speeds_to_twist(a) for a in ACTIONS]
        start = time.perf_counter()
        for i in range(steps):
            received.clear()
            if i % episode_length == 0:
                future = reset.call_async(Trigger.Request())
                while not future.done():
                    time.sleep(0.0005)
                received.wait(5.0)
                received.clear()
            command_pub.publish(twists[(i // 3) % len(twists)])
            if not received.wait(5.0):
                raise RuntimeError(f"no observation for step {i}")
        elapsed = time.perf_counter() - start
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown()
        sim.terminate()
        sim.wait(10)
    return steps / elapsed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=1000)
    args = parser.parse_args()
    core, core_cpu = core_steps_per_second(args.steps)
    ros = ros_steps_per_second(args.steps)
    print(f"load average (1 min) during the run: {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    print(f"core world steps per CPU second (one core):      {core_cpu:8.1f}   target >= 200")
    print(f"core world steps/s (physics + render, defaults): {core:8.1f}")
    print(f"ROS lockstep steps/s (separate client process):  {ros:8.1f}")
    print(f"ratio ROS / core:                                {ros / core:8.3f}   target >= 0.85")


if __name__ == "__main__":
    main()
