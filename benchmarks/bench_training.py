"""Training throughput, side by side in one run, with the same Runner loop and learner:

  1. DirectEnv: the world in this process, no ROS;
  2. the real AgentNode (RosEnv over a sim_node process), recording off;
  3. the same with the default recording (record:=light) and with everything (record:=all).

Prints env steps/s of each and the ratios the targets are stated in.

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

LEARNING_STARTS = 64  # early, so nearly every measured step pays for learning as in a real run


def measure(env: object, preset: str, episodes: int, max_steps: int, out: Path, hooks: object = None) -> float:
    dqn = make_config(preset, learning_starts=LEARNING_STARTS)
    run = RunConfig(episodes=episodes, max_steps=max_steps, output_dir=out)
    extra = {"hooks": hooks} if hooks is not None else {}
    start = time.perf_counter()
    records = Runner(env, run, dqn, log=lambda _line: None, **extra).execute()
    return sum(r.steps for r in records) / (time.perf_counter() - start)


def through_ros(preset: str, episodes: int, max_steps: int, record: str, out: Path) -> float:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from sar_agent.agent_node import AgentNode

    rclpy.init(args=["--ros-args", "-p", f"record:={record}", "-p", f"bag_dir:={out / 'bag'}"])
    node = AgentNode()
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    threading.Thread(target=executor.spin, daemon=True).start()
    try:
        return measure(node.env, preset, episodes, max_steps, out, hooks=node)
    finally:
        executor.shutdown()
        node.recorder.close()
        node.destroy_node()
        rclpy.shutdown()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--preset", default="paper")
    parser.add_argument("--episodes", type=int, default=3)
    parser.add_argument("--max-steps", type=int, default=400)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        direct = measure(DirectEnv(), args.preset, args.episodes, args.max_steps, root / "direct")
        sim = subprocess.Popen([str(Path(sys.executable).parent / "sim_node")], stdout=subprocess.DEVNULL,
                               stderr=subprocess.DEVNULL)
        try:
            ros = {mode: through_ros(args.preset, args.episodes, args.max_steps, mode, root / mode)
                   for mode in ("off", "light", "all")}
        finally:
            sim.terminate()
            sim.wait(10)
        sizes = {mode: sum(f.stat().st_size for f in (root / mode / "bag").glob("*.mcap")) for mode in ros}
    steps = args.episodes * args.max_steps
    print(f"preset {args.preset}, {args.episodes} episodes x {args.max_steps} steps, learning from step "
          f"{LEARNING_STARTS}")
    print(f"training steps/s, DirectEnv (one process):            {direct:7.1f}")
    for mode, rate in ros.items():
        print(f"training steps/s, AgentNode + sim_node, record={mode:5s}: {rate:7.1f}   "
              f"bag {sizes[mode] / 1e6:6.2f} MB ({sizes[mode] / max(steps, 1) / 1e3:.2f} kB/step)")
    print(f"ratio ROS (record=off) / direct:      {ros['off'] / direct:6.3f}   target >= 0.8")
    print(f"ratio record=light / record=off:      {ros['light'] / ros['off']:6.3f}   target >= 0.9")
    print(f"ratio record=all / record=off:        {ros['all'] / ros['off']:6.3f}")


if __name__ == "__main__":
    main()
