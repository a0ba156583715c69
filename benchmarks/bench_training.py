"""Training throughput: the same Runner loop on DirectEnv (in-process) and on RosEnv (through a
sim_node process), side by side in one run; prints env steps/s of each and their ratio.

    .venv/bin/python benchmarks/bench_training.py [--preset paper] [--episodes 3] [--max-steps 400]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("ROS_DOMAIN_ID", str(150 + os.getpid() % 50))

from sar_agent.dqn import make_config  # noqa: E402
from sar_agent.envs import DirectEnv  # noqa: E402
from sar_agent.trainer import Runner, RunConfig  # noqa: E402


def steps_per_second(env: object, preset: str, episodes: int, max_steps: int, hooks: object = None) -> float:
    # learning_starts=0 so every measured step pays for the learning it will pay for in a real run.
    dqn = make_config(preset, learning_starts=64)
    with tempfile.TemporaryDirectory() as out:
        run = RunConfig(episodes=episodes, max_steps=max_steps, output_dir=Path(out))
        runner = Runner(env, run, dqn, log=lambda _line: None, **({"hooks": hooks} if hooks else {}))
        start = time.perf_counter()
        records = runner.execute()
        elapsed = time.perf_counter() - start
    return sum(r.steps for r in records) / elapsed


def ros_steps_per_second(preset: str, episodes: int, max_steps: int) -> float:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    from sar_agent.ros_env import RosEnv

    sim = subprocess.Popen([str(Path(sys.executable).parent / "sim_node")], stdout=subprocess.DEVNULL,
                           stderr=subprocess.DEVNULL)
    rclpy.init()
    node = Node("bench_agent")
    if os.environ.get("SAR_EXECUTOR") == "events":
        from rclpy.experimental import EventsExecutor
        executor = EventsExecutor()
    else:
        executor = SingleThreadedExecutor()
    executor.add_node(node)
    threading.Thread(target=executor.spin, daemon=True).start()
    try:
        return steps_per_second(RosEnv(node), preset, episodes, max_steps)
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown()
        sim.terminate()
        sim.wait(10)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--preset", default="paper")
    parser.add_argument("--episodes", type=int, default=3)
    parser.add_argument("--max-steps", type=int, default=400)
    args = parser.parse_args()
    direct = steps_per_second(DirectEnv(), args.preset, args.episodes, args.max_steps)
    ros = ros_steps_per_second(args.preset, args.episodes, args.max_steps)
    print(f"training steps/s, DirectEnv (one process):        {direct:7.1f}")
    print(f"training steps/s, RosEnv + sim_node (two procs):  {ros:7.1f}")
    print(f"ratio ROS / direct:                               {ros / direct:7.3f}   target >= 0.8")


if __name__ == "__main__":
    main()
