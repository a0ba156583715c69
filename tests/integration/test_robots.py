"""agent_node drives the robots a user has: a fake e-puck2 (epuck_ros2) and a fake Webots e-puck
(webots_ros2_epuck on Jazzy), each a real rclpy node in this process, the agent a real process.

The agent runs one short greedy evaluation episode in realtime mode with a manual reset (the test
is the operator who calls ~/episode_ready); the fakes check what reached them.
"""

from __future__ import annotations

import csv
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from geometry_msgs.msg import Twist, TwistStamped
from rclpy.node import Node
from std_srvs.srv import Trigger

from sar_agent.bag.reader import bag_topics
from sar_agent.checkpoint import save_checkpoint
from sar_agent.dqn import DQNLearner
from sar_agent.presets import make_config
from sar_agent.task import ACTIONS
from sar_msgs_py.epuck import WheelSpeeds

from robots import EPUCK2_MAX_WHEEL_SPEED, FakeEpuck2, FakeRobot, FakeWebotsEpuck, stamp_ns
from rosgraph import ros_graph

pytestmark = pytest.mark.ros

BIN = Path(sys.executable).parent
STEPS = 6


def untrained_checkpoint(folder: Path) -> Path:
    """What evaluation loads (config and online weights), from a fresh `strong` learner."""
    learner = DQNLearner(make_config("strong"))
    path = folder / "untrained.pt"
    save_checkpoint(path, {"learner": {"config": learner.cfg.to_dict(), "online": learner.online.state_dict()}})
    return path


def operate(robot: FakeRobot, agent: subprocess.Popen, stop: threading.Event) -> None:
    """The operator: whenever the agent waits for the robot to be put in place, says it is."""
    client = robot.node.create_client(Trigger, "/sar_agent/episode_ready")
    while not stop.is_set() and agent.poll() is None:
        if client.wait_for_service(timeout_sec=0.2):
            client.call(Trigger.Request(), timeout_sec=2.0)
        time.sleep(0.3)


def drive(robot: FakeRobot, tmp_path: Path, *params: str) -> tuple[str, Path]:
    """Runs the agent against ``robot`` for one evaluation episode; (its log, its run folder)."""
    out, log = tmp_path / "run", tmp_path / "agent.log"
    args = [str(BIN / "agent_node"), "--ros-args", "-p", "mode:=eval", "-p", "eval_episodes:=1",
            "-p", f"max_steps:={STEPS}", "-p", f"checkpoint:={untrained_checkpoint(tmp_path)}",
            "-p", f"output_dir:={out}", "-p", "record:=all", "-p", f"bag_dir:={tmp_path / 'bag'}"]
    for param in params:
        args += ["-p", param]
    env = {**os.environ, "PYTHONUNBUFFERED": "1", "RCUTILS_LOGGING_BUFFERED_STREAM": "0"}
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    stop = threading.Event()
    with log.open("w") as handle:
        agent = subprocess.Popen(args, env=env, stdout=handle, stderr=subprocess.STDOUT)
        operator = threading.Thread(target=operate, args=(robot, agent, stop), daemon=True)
        operator.start()
        try:
            agent.wait(timeout=90)
        except subprocess.TimeoutExpired:
            agent.kill()
            agent.wait()
        finally:
            stop.set()
            operator.join(timeout=5)
    text = log.read_text()
    assert agent.returncode == 0, text[-3000:]
    return text, out


def episode_rows(out: Path) -> list[dict[str, str]]:
    with (out / "eval_1_untrained.csv").open() as handle:  # named after the weights evaluated
        return list(csv.DictReader(handle))


def assert_drove_the_action_table(robot: FakeRobot, limit: float) -> None:
    """Every command the driver turned into wheel speeds is a stop or one of the five actions,
    exactly (the agent used the driver's own wheel geometry), and within the motor limit."""
    allowed = [WheelSpeeds(0.0, 0.0), *(a.wheels for a in ACTIONS)]
    assert len(robot.received) >= 1 + STEPS  # the reset's stop, then one command per step
    for command in robot.received:
        # A Twist round trip can land a few ulps above a full-speed wheel (6.280000000000001).
        assert max(abs(command.wheels.left), abs(command.wheels.right)) <= limit * (1 + 1e-9)
        assert any(abs(command.wheels.left - w.left) < 1e-9 and abs(command.wheels.right - w.right) < 1e-9
                   for w in allowed), command.wheels
    assert robot.received[0].wheels == WheelSpeeds(0.0, 0.0)  # reset stops the robot before the operator


def test_the_agent_drives_an_epuck2_over_its_driver_topics(tmp_path: Path) -> None:
    with ros_graph() as (context, executor):
        node = Node("epuck_driver", context=context)
        executor.add_node(node)
        robot = FakeEpuck2(node)
        log, out = drive(robot, tmp_path, "robot_profile:=epuck2")
    assert all(isinstance(c.message, Twist) for c in robot.received)
    assert_drove_the_action_table(robot, EPUCK2_MAX_WHEEL_SPEED)
    # Commands hold for a control period of the camera's stamps (10 Hz: five frames each).
    step_times = [c.clock_ns for c in robot.received[1:]]
    assert all(0.4e9 < b - a < 0.9e9 for a, b in zip(step_times, step_times[1:])), step_times
    rows = episode_rows(out)
    assert len(rows) == 1 and int(rows[0]["steps"]) <= STEPS
    assert "rejected" not in log and "dropped" not in log
    # camera_info says 640x480 with fx 940.8: 2 atan(320 / 940.8) = 0.656 rad, narrower than the trained 0.84.
    assert "camera horizontal field of view is 0.656 rad" in log and "0.840 rad" in log
    # camera_info is read once: the agent's subscription is gone by its last commands.
    assert robot.info_subscribers[-1] == 0, robot.info_subscribers
    topics = bag_topics(tmp_path / "bag")
    assert topics["/image_raw"].type_name == "sensor_msgs/msg/Image"
    assert topics["/cmd_vel"].type_name == "geometry_msgs/msg/Twist"
    # agent/status, heard by the robot: what it received, the camera it found, and a warning level.
    status = robot.agent_status
    assert status["robot_profile"] == "epuck2" and status["camera"] == "640x480"
    assert int(status["frames"]) > 20 and "rejected_image_raw" not in status
    assert robot.agent_status_level == 1  # WARN: the camera is not the trained one


def test_the_agent_takes_the_epuck2s_compressed_frames(tmp_path: Path) -> None:
    """For a robot on Wi-Fi: image_raw/compressed (JPEG), decoded with Pillow."""
    with ros_graph() as (context, executor):
        node = Node("epuck_driver", context=context)
        executor.add_node(node)
        robot = FakeEpuck2(node)
        log, out = drive(robot, tmp_path, "robot_profile:=epuck2", "image_transport:=compressed")
    assert_drove_the_action_table(robot, EPUCK2_MAX_WHEEL_SPEED)
    assert len(episode_rows(out)) == 1 and "dropped" not in log
    assert int(robot.agent_status["frames"]) > 20
    assert bag_topics(tmp_path / "bag")["/image_raw/compressed"].type_name == "sensor_msgs/msg/CompressedImage"


def test_the_agent_drives_a_webots_epuck_with_stamped_commands_on_sim_time(tmp_path: Path) -> None:
    with ros_graph() as (context, executor):
        node = Node("webots_driver", context=context)
        executor.add_node(node)
        robot = FakeWebotsEpuck(node)
        log, out = drive(robot, tmp_path, "robot_profile:=webots_epuck", "use_sim_time:=true")
    assert all(isinstance(c.message, TwistStamped) for c in robot.received)
    assert all(c.message.header.frame_id == "base_link" for c in robot.received)
    # Stamped on Webots' /clock (sim time from 1000 s), at most a controller period or so before arrival.
    for command in robot.received:
        assert FakeWebotsEpuck.START_NS < stamp_ns(command.message) <= command.clock_ns + 50_000_000
        assert command.clock_ns - stamp_ns(command.message) < 300_000_000
    assert_drove_the_action_table(robot, 6.28)
    assert len(episode_rows(out)) == 1
    assert "dropped" not in log and "field of view" not in log  # Webots' camera is the trained one
    assert bag_topics(tmp_path / "bag")["/camera/image_color"].type_name == "sensor_msgs/msg/Image"
