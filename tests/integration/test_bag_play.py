"""bag_play as a subprocess republishes a bag: same messages, same bytes, plus /clock."""

from __future__ import annotations

import os

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("ROS_DOMAIN_ID", str(100 + os.getpid() % 100))

import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import pytest  # noqa: E402
import rclpy  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.qos import QoSProfile  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402

from sar_agent.bag.reader import read_all  # noqa: E402

import bagtools  # noqa: E402

pytestmark = pytest.mark.ros
ROOT = Path(__file__).resolve().parents[2]


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(str(ROOT / p) for p in ("sar_agent", "sar_msgs_py"))
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"  # and the module's private domain id
    return env


def test_bag_play_republishes_identical_bytes(tmp_path: Path) -> None:
    specs = bagtools.plan_run(n_train=2, n_eval=0, n_random=0, max_steps=12)
    run = bagtools.write_run(tmp_path / "run", specs)
    recorded, _ = read_all(run.folder, topics=["odom", "agent/step"])
    expected = {t: [m.data for m in recorded if m.topic == t] for t in ("/odom", "/agent/step")}
    last_time = recorded[-1].log_time_ns

    ctx = rclpy.context.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node("bag_play_test", context=ctx)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    got: dict[str, list[bytes]] = {"/odom": [], "/agent/step": []}
    clock: list[int] = []
    qos = QoSProfile(depth=200)
    node.create_subscription(Odometry, "odom", got["/odom"].append, qos, raw=True)
    node.create_subscription(DiagnosticArray, "agent/step", got["/agent/step"].append, qos,
                             raw=True)
    node.create_subscription(
        Clock, "/clock", lambda m: clock.append(m.clock.sec * 10**9 + m.clock.nanosec), qos)
    proc = subprocess.Popen(
        [sys.executable, "-m", "sar_agent.bag.play", str(run.folder), "--rate", "25",
         "--topics", "odom", "agent/step", "--wait-subscribers", "10"],
        env=_env(), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        deadline, exited = time.monotonic() + 30, None
        while time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
            if exited is None and proc.poll() is not None:
                exited = time.monotonic()
            done = all(len(got[t]) >= len(expected[t]) for t in got)
            if exited is not None and (done or time.monotonic() - exited > 3):
                break  # player finished and everything arrived (or 3 s to drain passed)
    finally:
        if proc.poll() is None:
            proc.kill()
        output = proc.communicate(timeout=10)[0]
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=ctx)
    assert proc.returncode == 0, output
    assert {t: len(v) for t, v in got.items()} == {t: len(v) for t, v in expected.items()}
    assert got["/odom"] == expected["/odom"]  # 724-byte CDR: byte for byte
    # Fast DDS rounds a serialized payload up to a multiple of 4 bytes on the wire, so a
    # recorded message of another length arrives with up to 3 zero bytes appended.
    for received, sent in zip(got["/agent/step"], expected["/agent/step"]):
        assert received == sent + bytes(-len(sent) % 4)
    assert clock and clock[-1] == last_time and clock == sorted(clock)


def test_bag_play_rejects_a_non_bag(tmp_path: Path) -> None:
    proc = subprocess.run([sys.executable, "-m", "sar_agent.bag.play", str(tmp_path / "nope")],
                          env=_env(), capture_output=True, text=True, timeout=30)
    assert proc.returncode == 2 and "bag_play: error:" in proc.stderr
