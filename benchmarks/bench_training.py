"""Training throughput, side by side in one run, with the same Runner loop and learner:

  1. DirectEnv: the world in this process, no ROS;
  2. the real AgentNode (RosEnv over a sim_node process), recording off;
  3. the same with the default recording (record:=light) and with everything (record:=all).

Prints env steps/s of each and the ratios the targets are stated in. The four run in turn, in
rounds, on the same arenas, so that a slow patch of this shared machine hits all of them: the
ratios printed are medians of the per-round ratios.

    .venv/bin/python benchmarks/bench_training.py [--preset strong] [--episodes 2] [--max-steps 300] [--rounds 3]
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("ROS_DOMAIN_ID", str(150 + os.getpid() % 50))

from sar_agent.envs import DirectEnv  # noqa: E402
from sar_agent.presets import make_config  # noqa: E402
from sar_agent.trainer import RunConfig, Runner  # noqa: E402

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


MODES = ("off", "light", "all")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--preset", default="strong")
    parser.add_argument("--episodes", type=int, default=2)
    parser.add_argument("--max-steps", type=int, default=300)
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args()
    rates: dict[str, list[float]] = {"direct": [], **{mode: [] for mode in MODES}}
    sizes: dict[str, int] = {}
    with tempfile.TemporaryDirectory() as tmp:
        sim = subprocess.Popen([str(Path(sys.executable).parent / "sim_node")], stdout=subprocess.DEVNULL,
                               stderr=subprocess.DEVNULL)
        try:
            for round_index in range(args.rounds):
                root = Path(tmp) / f"round{round_index}"
                rates["direct"].append(measure(DirectEnv(), args.preset, args.episodes, args.max_steps,
                                               root / "direct"))
                for mode in MODES:
                    rates[mode].append(through_ros(args.preset, args.episodes, args.max_steps, mode, root / mode))
                    sizes[mode] = sum(f.stat().st_size for f in (root / mode / "bag").glob("*.mcap"))
                print(f"round {round_index + 1}: " + "  ".join(f"{k} {v[-1]:.1f}" for k, v in rates.items()),
                      flush=True)
        finally:
            sim.terminate()
            sim.wait(10)

    def ratio(a: str, b: str) -> float:
        return statistics.median(x / y for x, y in zip(rates[a], rates[b]))

    steps = args.episodes * args.max_steps
    print(f"preset {args.preset}, {args.episodes} episodes x {args.max_steps} steps per run, {args.rounds} rounds, "
          f"learning from step {LEARNING_STARTS}; load average (1 min) {os.getloadavg()[0]:.2f}")
    print(f"training steps/s, DirectEnv (one process):            {statistics.median(rates['direct']):7.1f}")
    for mode in MODES:
        print(f"training steps/s, AgentNode + sim_node, record={mode:5s}: {statistics.median(rates[mode]):7.1f}   "
              f"bag {sizes[mode] / 1e6:6.2f} MB ({sizes[mode] / max(steps, 1) / 1e3:.2f} kB/step)")
    print(f"ratio ROS (record=off) / direct:      {ratio('off', 'direct'):6.3f}   target >= 0.8")
    print(f"ratio record=light / record=off:      {ratio('light', 'off'):6.3f}   target >= 0.9")
    print(f"ratio record=all / record=off:        {ratio('all', 'off'):6.3f}")


if __name__ == "__main__":
    main()
