"""sim_node as a real separate process, talked to over DDS from this process (own rclpy Context).

conftest.py confines DDS to localhost and gives the session its own ROS_DOMAIN_ID; every sim_node
started here inherits that environment. One default lockstep sim serves most tests (module scope);
the tests that need other parameters start a second sim in a namespace of its own.
"""

from __future__ import annotations

import math
import os
import re
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import rclpy
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, Twist
from nav_msgs.msg import Odometry
from rcl_interfaces.srv import DescribeParameters, GetParameters, ListParameters, SetParameters
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo, Image
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger
from visualization_msgs.msg import Marker, MarkerArray

from sar_msgs_py import epuck
from sar_msgs_py.conversions import image_to_array, time_to_nanoseconds
from sar_sim.arena import generate_arena
from sar_sim.config import ArenaConfig, SimConfig

from parameters import flatten
from rosgraph import spin_until

pytestmark = pytest.mark.ros

SIM_NODE = Path(sys.executable).parent / "sim_node"
SIM_YAML = Path(__file__).resolve().parents[2] / "sar_sim" / "config" / "sim.yaml"
OBSERVATION = ("image_raw", "camera_info", "odom", "victim_pose", "clock")
TYPES = {"image_raw": Image, "camera_info": CameraInfo, "odom": Odometry, "victim_pose": PoseStamped}
# Declared by rclpy itself on every node, not by sim_node.
RCLPY_PARAMETERS = {"use_sim_time", "start_type_description_service"}
DYNAMIC = {"seed", "arena_index", "layout", "randomization", "shift"}
STEP_TIMEOUT = 10.0  # s of wall time for anything that normally takes milliseconds

RELIABLE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)
BEST_EFFORT = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT,
                         durability=DurabilityPolicy.VOLATILE)
LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
COMMANDS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)

assert os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE") == "LOCALHOST", "conftest.py must run first"
assert os.environ.get("ROS_DOMAIN_ID"), "conftest.py must run first"


# --- helpers -----------------------------------------------------------------------------------
def stamp_ns(msg: object) -> int:
    return time_to_nanoseconds(msg.clock if isinstance(msg, Clock) else msg.header.stamp)


def twist(linear_x: float = 0.0, angular_z: float = 0.0) -> Twist:
    msg = Twist()
    msg.linear.x, msg.angular.z = float(linear_x), float(angular_z)
    return msg


def wheels(*values: float) -> Float64MultiArray:
    return Float64MultiArray(data=[float(v) for v in values])


def status_values(msg: DiagnosticArray) -> dict[str, str]:
    return {kv.key: kv.value for kv in msg.status[0].values}


class Ros:
    """This test process's side of the graph: its own Context, one node, a background executor."""

    def __init__(self) -> None:
        self.context = rclpy.context.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node("sim_node_test_client", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=spin_until, args=(self.executor, self._stop), daemon=True)
        self._thread.start()
        self._clients: dict[tuple[type, str], object] = {}

    def call(self, srv_type: type, name: str, request: object, timeout: float = STEP_TIMEOUT) -> object:
        key = (srv_type, name)
        if key not in self._clients:
            self._clients[key] = self.node.create_client(srv_type, name)
        client = self._clients[key]
        assert client.wait_for_service(timeout_sec=timeout), f"service {name} is not available"
        future = client.call_async(request)
        done = threading.Event()
        future.add_done_callback(lambda _: done.set())
        assert done.wait(timeout), f"no response from {name} within {timeout} s"
        return future.result()

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5.0)
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


class Recorder:
    """Everything one sim publishes, in arrival order, per topic."""

    def __init__(self, ros: Ros, namespace: str = "") -> None:
        self._node = ros.node
        self._cv = threading.Condition()
        self.msgs: dict[str, list] = {k: [] for k in (*OBSERVATION, "markers", "status")}
        prefix = f"{namespace}/" if namespace else ""
        self._subs = [self._node.create_subscription(t, prefix + k, self._callback(k), RELIABLE)
                      for k, t in TYPES.items()]
        self._subs.append(self._node.create_subscription(Clock, "/clock", self._callback("clock"), BEST_EFFORT))
        self._subs.append(self._node.create_subscription(MarkerArray, prefix + "arena_markers",
                                                         self._callback("markers"), LATCHED))
        self._subs.append(self._node.create_subscription(DiagnosticArray, prefix + "sim/status",
                                                         self._callback("status"), RELIABLE))

    def _callback(self, key: str) -> Callable[[object], None]:
        def store(msg: object) -> None:
            with self._cv:
                self.msgs[key].append(msg)
                self._cv.notify_all()
        return store

    def mark(self) -> dict[str, int]:
        with self._cv:
            return {k: len(v) for k, v in self.msgs.items()}

    def since(self, key: str, mark: dict[str, int]) -> list:
        with self._cv:
            return list(self.msgs[key][mark[key]:])

    def wait(self, predicate: Callable[[], bool], timeout: float = STEP_TIMEOUT) -> bool:
        with self._cv:
            return self._cv.wait_for(predicate, timeout)

    def wait_counts(self, mark: dict[str, int], n: int, keys: tuple[str, ...] = OBSERVATION,
                    timeout: float = STEP_TIMEOUT) -> bool:
        return self.wait(lambda: all(len(self.msgs[k]) >= mark[k] + n for k in keys), timeout)

    def close(self) -> None:
        for sub in self._subs:
            self._node.destroy_subscription(sub)


_SIMS: list[Sim] = []  # every sim started in this module, for the logs of a failing test


class Sim:
    """One sim_node process plus its recorder and command publishers in the test process."""

    def __init__(self, ros: Ros, log_dir: Path, name: str, parameters: dict[str, object] | None = None,
                 namespace: str = "") -> None:
        self.ros, self.name, self.namespace = ros, name, namespace
        args = ["--ros-args", "--log-level", "info"]
        if namespace:
            args += ["-r", f"__ns:={namespace}"]
        for key, value in (parameters or {}).items():
            args += ["-p", f"{key}:={value}"]
        self.log_path = log_dir / f"{name}.log"
        self._log = open(self.log_path, "w")
        env = dict(os.environ)  # ROS_DOMAIN_ID and ROS_AUTOMATIC_DISCOVERY_RANGE from conftest.py
        env["PYTHONUNBUFFERED"] = "1"
        env["ROS_LOG_DIR"] = str(log_dir / f"{name}-ros-log")
        self.proc = subprocess.Popen([str(SIM_NODE), *args], env=env, stdout=self._log, stderr=subprocess.STDOUT)
        _SIMS.append(self)
        self.rec = Recorder(ros, namespace)
        prefix = f"{namespace}/" if namespace else ""
        self.cmd_vel = ros.node.create_publisher(Twist, prefix + "cmd_vel", COMMANDS)
        self.wheel_velocities = ros.node.create_publisher(Float64MultiArray, prefix + "wheel_velocities", COMMANDS)
        self.node_name = f"{namespace}/sar_sim" if namespace else "/sar_sim"
        self.reset_service = f"{namespace}/reset" if namespace else "/reset"

    def tail(self, lines: int = 60) -> str:
        if not self._log.closed:
            self._log.flush()
        text = self.log_path.read_text(errors="replace").splitlines()
        return f"----- {self.name} (pid {self.proc.pid}, exit {self.proc.poll()}) {self.log_path} -----\n" + \
            "\n".join(text[-lines:])

    def wait_ready(self, lockstep: bool = True) -> None:
        """Commands are heard and observations received: one stop command, one observation set."""
        deadline = time.monotonic() + 30.0
        while (self.cmd_vel.get_subscription_count() < 1 or self.wheel_velocities.get_subscription_count() < 1):
            assert self.proc.poll() is None, self.tail()
            assert time.monotonic() < deadline, "sim_node never subscribed to the commands\n" + self.tail()
            time.sleep(0.05)
        assert self.rec.wait(lambda: len(self.rec.msgs["markers"]) > 0, 20.0), "no arena markers\n" + self.tail()
        if not lockstep:
            return
        while True:
            mark = self.rec.mark()
            self.cmd_vel.publish(twist())
            if self.rec.wait_counts(mark, 1, timeout=2.0):
                break
            assert time.monotonic() < deadline, "no observation for a command\n" + self.tail()
        time.sleep(0.3)  # any late duplicate of the warm-up lands before the tests look

    def step(self, publisher: object, msg: object) -> dict[str, object]:
        """Publish one command and return the observation set it produced."""
        mark = self.rec.mark()
        publisher.publish(msg)
        assert self.rec.wait_counts(mark, 1), f"no observation for {msg}\n" + self.tail()
        return {k: self.rec.since(k, mark)[0] for k in OBSERVATION}

    def reset(self) -> tuple[Trigger.Response, dict[str, int]]:
        """Call reset; returns the response and the parsed seed, arena_index and stamp_ns."""
        response = self.ros.call(Trigger, self.reset_service, Trigger.Request())
        assert response.success, response.message
        match = re.search(r"seed=(\d+) arena_index=(\d+) stamp_ns=(\d+)", response.message)
        assert match, response.message
        return response, {"seed": int(match[1]), "arena_index": int(match[2]), "stamp_ns": int(match[3])}

    def set_parameters(self, **values: object) -> list:
        request = SetParameters.Request(parameters=[Parameter(k, value=v).to_parameter_msg()
                                                    for k, v in values.items()])
        return list(self.ros.call(SetParameters, f"{self.node_name}/set_parameters", request).results)

    def get_parameters(self, *names: str) -> dict[str, object]:
        response = self.ros.call(GetParameters, f"{self.node_name}/get_parameters",
                                 GetParameters.Request(names=list(names)))
        return {n: parameter_value_to_python(v) for n, v in zip(names, response.values)}

    def status(self, until: Callable[[dict[str, str]], bool] = lambda values: True,
               timeout: float = 10.0) -> dict[str, str]:
        """Counters of the first sim/status message from now on for which ``until`` holds."""
        mark = self.rec.mark()
        found: list[dict[str, str]] = []

        def check() -> bool:
            found[:] = [status_values(m) for m in self.rec.msgs["status"][mark["status"]:]]
            return any(until(values) for values in found)

        assert self.rec.wait(check, timeout), f"no matching sim/status message: {found[-1:]}\n" + self.tail()
        return next(values for values in found if until(values))

    def stop(self) -> int | None:
        self.rec.close()
        self.ros.node.destroy_publisher(self.cmd_vel)
        self.ros.node.destroy_publisher(self.wheel_velocities)
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout=10.0)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=10.0)
        self._log.close()
        return self.proc.returncode


# --- fixtures ----------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def ros():
    session = Ros()
    yield session
    session.close()


@pytest.fixture(scope="module")
def log_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("sim_node_logs")


@pytest.fixture(scope="module")
def sim(ros: Ros, log_dir: Path):
    """The default lockstep sim, shared by the module to keep the runtime low."""
    process = Sim(ros, log_dir, "default")
    try:
        process.wait_ready()
        yield process
    finally:
        died = process.proc.poll()
        code = process.stop()
        assert died is None, f"the default sim_node died during the tests (exit {died})\n" + process.tail(200)
        assert code == 0, f"sim_node did not exit cleanly on SIGINT (exit {code})\n" + process.tail()


@pytest.fixture(autouse=True)
def _sim_logs_on_failure(request: pytest.FixtureRequest):
    failed_before = request.session.testsfailed
    yield
    if request.session.testsfailed > failed_before and _SIMS:
        text = "\n".join(s.tail() for s in _SIMS)
        capture = request.config.pluginmanager.getplugin("capturemanager")
        if capture is not None:
            with capture.global_and_fixture_disabled():
                sys.stderr.write(f"\n{text}\n")
        else:
            sys.stderr.write(f"\n{text}\n")


def _assert_one_observation_set(observation: dict[str, object]) -> int:
    stamps = {k: stamp_ns(m) for k, m in observation.items()}
    assert len(set(stamps.values())) == 1, stamps
    return stamps["image_raw"]


def _lockstep_run(sim: Sim, publisher: object, commands: list, period_ns: int) -> list[dict[str, object]]:
    start = sim.rec.mark()
    observations = [sim.step(publisher, command) for command in commands]
    time.sleep(1.0)  # a pause: lockstep publishes nothing without a command
    for key in OBSERVATION:
        assert len(sim.rec.since(key, start)) == len(commands), (key, len(sim.rec.since(key, start)))
    stamps = [_assert_one_observation_set(o) for o in observations]
    assert np.diff(stamps).tolist() == [period_ns] * (len(commands) - 1), stamps
    return observations


# --- the default sim ---------------------------------------------------------------------------
def test_default_yaml_matches_declared_parameters(sim: Sim, ros: Ros) -> None:
    defaults = flatten(yaml.safe_load(SIM_YAML.read_text())["sar_sim"]["ros__parameters"])
    listed = ros.call(ListParameters, "/sar_sim/list_parameters", ListParameters.Request()).result.names
    declared = set(listed) - RCLPY_PARAMETERS
    assert declared == set(defaults), (sorted(declared - set(defaults)), sorted(set(defaults) - declared))
    # The node was started without the file: its built-in defaults must be the file's values and types.
    values = sim.get_parameters(*sorted(defaults))
    for name, expected in defaults.items():
        assert values[name] == expected and type(values[name]) is type(expected), (name, values[name], expected)
    described = ros.call(DescribeParameters, "/sar_sim/describe_parameters",
                         DescribeParameters.Request(names=sorted(defaults))).descriptors
    for descriptor in described:
        assert descriptor.read_only == (descriptor.name not in DYNAMIC), descriptor.name
        assert descriptor.description, descriptor.name


def test_lockstep_gives_one_observation_set_per_cmd_vel(sim: Sim) -> None:
    commands = [twist(0.05, 0.0), twist(0.0, 1.0), twist(0.1, -0.5), twist(), twist(0.03, 0.2), twist(0.05)]
    observations = _lockstep_run(sim, sim.cmd_vel, commands, period_ns=500_000_000)
    last = observations[-1]
    image = image_to_array(last["image_raw"])
    assert image.dtype == np.uint8 and image.shape == (epuck.CAMERA_HEIGHT, epuck.CAMERA_WIDTH, 3)
    info = last["camera_info"]
    assert (info.width, info.height) == (52, 39)
    fx = (52 / 2) / math.tan(epuck.CAMERA_HORIZONTAL_FOV / 2)
    assert list(info.k) == pytest.approx([fx, 0, 25.5, 0, fx, 19.0, 0, 0, 1])
    assert last["image_raw"].header.frame_id == info.header.frame_id == "camera_optical_frame"
    odom = last["odom"]
    assert (odom.header.frame_id, odom.child_frame_id) == ("odom", "base_link")
    assert last["victim_pose"].header.frame_id == "odom"


def _cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")  # utime + stime


def test_lockstep_polls_for_commands_only_while_they_flow(sim: Sim) -> None:
    """command_poll_period keeps the node hot between steps; an idle node must not spin."""
    for _ in range(20):
        sim.step(sim.cmd_vel, twist(0.05))
    time.sleep(0.5)
    before = _cpu_seconds(sim.proc.pid)
    time.sleep(2.0)
    idle_cpu = _cpu_seconds(sim.proc.pid) - before
    assert idle_cpu < 0.4, f"idle lockstep sim_node used {idle_cpu:.2f} s of CPU in 2 s"


def test_lockstep_gives_one_observation_set_per_wheel_velocities(sim: Sim) -> None:
    commands = [wheels(3.0, 3.0), wheels(-2.0, 2.0), wheels(0.0, 0.0), wheels(6.28, 5.0), wheels(1.0, 1.0)]
    _lockstep_run(sim, sim.wheel_velocities, commands, period_ns=500_000_000)


def test_reset_builds_a_new_arena_and_publishes_one_observation(sim: Sim, ros: Ros) -> None:
    mark = sim.rec.mark()
    response, parsed = sim.reset()
    assert f"seed={parsed['seed']}" in response.message and f"arena_index={parsed['arena_index']}" in response.message
    assert sim.rec.wait_counts(mark, 1), "no observation after reset\n" + sim.tail()
    assert sim.rec.wait(lambda: len(sim.rec.msgs["markers"]) > mark["markers"]), "no markers after reset"
    time.sleep(0.5)
    for key in OBSERVATION:
        assert len(sim.rec.since(key, mark)) == 1, key
    observation = {k: sim.rec.since(k, mark)[0] for k in OBSERVATION}
    assert _assert_one_observation_set(observation) == parsed["stamp_ns"]

    layout = generate_arena(ArenaConfig(), parsed["seed"], parsed["arena_index"])
    position = observation["odom"].pose.pose.position
    assert 0.5 - 0.005 <= position.x <= 1.0 and 0.5 - 0.005 <= position.y <= 1.0, position
    assert (position.x, position.y) == pytest.approx(layout.agent_xy, abs=5e-3)
    victim = observation["victim_pose"].pose.position
    assert -1.0 <= victim.x <= -0.5 and -1.0 <= victim.y <= -0.5, victim
    assert (victim.x, victim.y) == pytest.approx(layout.victim_xy, abs=1e-6)

    # Latched: a subscriber that joins after the reset still gets the current arena.
    late = Recorder(ros)
    try:
        assert late.wait(lambda: len(late.msgs["markers"]) > 0), "latched arena_markers not received"
        markers = late.msgs["markers"][-1].markers
    finally:
        late.close()
    assert markers[0].action == Marker.DELETEALL
    obstacles = [m for m in markers if m.ns == "obstacles"]
    assert len(obstacles) == 20
    assert len([m for m in markers if m.ns == "walls"]) == 4 and len([m for m in markers if m.ns == "victim"]) == 1
    assert [v for m in obstacles for v in (m.pose.position.x, m.pose.position.y)] == \
        pytest.approx([v for o in layout.obstacles for v in (o.x, o.y)])


def test_seed_and_arena_index_parameters_select_the_arena(sim: Sim) -> None:
    try:
        assert all(r.successful for r in sim.set_parameters(seed=7, arena_index=3))
        assert sim.get_parameters("seed", "arena_index") == {"seed": 7, "arena_index": 3}
        first_images = []
        for _ in range(2):
            mark = sim.rec.mark()
            response, parsed = sim.reset()
            assert (parsed["seed"], parsed["arena_index"]) == (7, 3), response.message
            assert sim.rec.wait_counts(mark, 1, keys=("image_raw",))
            image = sim.rec.since("image_raw", mark)[0]
            assert stamp_ns(image) == parsed["stamp_ns"]
            first_images.append(bytes(image.data))
            for command in (twist(0.1), twist(0.0, 1.0), twist(0.1)):  # some history in between
                sim.step(sim.cmd_vel, command)
        assert first_images[0] == first_images[1]

        # The node's first image is the pure core's, pixel for pixel.
        from sar_sim.world import World
        world = World(SimConfig())
        try:
            world.reset(generate_arena(ArenaConfig(), 7, 3))
            assert world.render().tobytes() == first_images[0]
        finally:
            world.close()

        assert all(r.successful for r in sim.set_parameters(arena_index=4))
        mark = sim.rec.mark()
        _, parsed = sim.reset()
        assert (parsed["seed"], parsed["arena_index"]) == (7, 4)
        assert sim.rec.wait_counts(mark, 1, keys=("image_raw",))
        assert bytes(sim.rec.since("image_raw", mark)[0].data) != first_images[0]
        # -1: the arena after the last one.
        assert all(r.successful for r in sim.set_parameters(arena_index=-1))
        _, parsed = sim.reset()
        assert (parsed["seed"], parsed["arena_index"]) == (7, 5)
    finally:
        sim.set_parameters(seed=0, arena_index=-1)


def test_invalid_parameter_changes_are_refused(sim: Sim) -> None:
    for name, value in (("image_width", 64), ("control_period", 0.25), ("mode", "realtime"),
                        ("num_obstacles", 5)):
        before = sim.get_parameters(name)[name]
        [result] = sim.set_parameters(**{name: value})
        assert not result.successful, name
        assert "read-only" in result.reason.lower() or "read only" in result.reason.lower(), result.reason
        assert sim.get_parameters(name)[name] == before
    for name, value in (("seed", "seven"), ("seed", -1), ("arena_index", -2), ("seed", 1.5)):
        [result] = sim.set_parameters(**{name: value})
        assert not result.successful, (name, value)
    assert sim.get_parameters("seed", "arena_index") == {"seed": 0, "arena_index": -1}
    assert sim.proc.poll() is None


# Rejected (no step): non-finite, overflowing to infinite wheel speeds, wrong lengths.
BAD_CMD_VEL = [twist(math.nan, 0.0), twist(0.0, math.nan), twist(math.inf, 0.0), twist(0.0, -math.inf),
               twist(math.nan, math.inf), twist(1e308, 0.0), twist(-1e308, 1.0), twist(1.7e308, -1.7e308),
               twist(math.inf, math.inf)]
BAD_WHEELS = [wheels(), wheels(1.0), wheels(1.0, 2.0, 3.0), wheels(math.nan, 1.0), wheels(1.0, math.nan),
              wheels(math.inf, 0.0), wheels(0.0, -math.inf), wheels(math.nan), wheels(math.nan, math.nan, 1.0)]
# Each burst ends with a command that steps: valid ones and clipped ones (1e30 is finite: clipped).
CMD_VEL_ENDS = [(twist(0.05, 0.3), False), (twist(1e30, 0.0), True), (twist(0.0, 0.5), False),
                (twist(0.5, 3.0), True), (twist(0.0, 1e30), True)]
WHEEL_ENDS = [(wheels(2.0, 3.0), False), (wheels(1e30, -1e30), True), (wheels(-1.0, 1.0), False),
              (wheels(100.0, 50.0), True)]


def test_malformed_commands_are_survived_and_counted(sim: Sim) -> None:
    # The sim's command queues are keep-last 10. A burst of at most 10 per topic, ended by a command
    # that steps, and waiting for that step's observation before the next burst, means nothing is
    # dropped: the counters must match exactly what was sent.
    bursts = 170
    before = sim.status()
    mark = sim.rec.mark()
    sent = {"rejected_cmd_vel": 0, "rejected_wheel_velocities": 0, "clipped_cmd_vel": 0,
            "clipped_wheel_velocities": 0, "steps": 0}
    for burst in range(bursts):
        burst_mark = sim.rec.mark()
        for msg in BAD_CMD_VEL:
            sim.cmd_vel.publish(msg)
        for msg in BAD_WHEELS:
            sim.wheel_velocities.publish(msg)
        end_twist, twist_clipped = CMD_VEL_ENDS[burst % len(CMD_VEL_ENDS)]
        end_wheels, wheels_clipped = WHEEL_ENDS[burst % len(WHEEL_ENDS)]
        sim.cmd_vel.publish(end_twist)
        sim.wheel_velocities.publish(end_wheels)
        sent["rejected_cmd_vel"] += len(BAD_CMD_VEL)
        sent["rejected_wheel_velocities"] += len(BAD_WHEELS)
        sent["clipped_cmd_vel"] += twist_clipped
        sent["clipped_wheel_velocities"] += wheels_clipped
        sent["steps"] += 2
        # Every topic of both sets, so the next mark starts after them (image_raw is not the last).
        assert sim.rec.wait_counts(burst_mark, 2), \
            f"burst {burst}: no observation\n" + sim.tail()
        assert sim.proc.poll() is None, sim.tail()
    malformed = sent["rejected_cmd_vel"] + sent["rejected_wheel_velocities"]
    assert malformed >= 3000

    # Still alive and still stepping.
    assert sim.proc.poll() is None, sim.tail()
    _assert_one_observation_set(sim.step(sim.cmd_vel, twist(0.05)))
    sent["steps"] += 1
    time.sleep(0.5)
    assert len(sim.rec.since("image_raw", mark)) == sent["steps"]
    for odom in sim.rec.since("odom", mark):
        pose, vel = odom.pose.pose, odom.twist.twist
        values = (pose.position.x, pose.position.y, pose.orientation.z, pose.orientation.w,
                  vel.linear.x, vel.linear.y, vel.angular.z)
        assert all(math.isfinite(v) for v in values), values
        assert abs(pose.position.x) < 1.0 and abs(pose.position.y) < 1.0

    expected_steps = int(before.get("steps", 0)) + sent["steps"]
    after = sim.status(until=lambda values: int(values.get("steps", 0)) >= expected_steps)
    for key, count in sent.items():
        delta = int(after.get(key, 0)) - int(before.get(key, 0))
        assert delta == count, (key, delta, count, after)
    assert int(after.get("non_finite_state", 0)) == 0


# --- other sims --------------------------------------------------------------------------------
def test_parameters_are_respected(ros: Ros, log_dir: Path) -> None:
    custom = Sim(ros, log_dir, "custom", {"image_width": 64, "image_height": 48, "num_obstacles": 5,
                                          "control_period": 0.25, "physic_hz": 480}, namespace="/second")
    try:
        custom.wait_ready()
        # A mistyped name is not taken silently: the node names the one meant, and runs on.
        assert "unknown parameter 'physic_hz' (did you mean 'physics_hz'?)" in custom.tail(), custom.tail()
        markers = custom.rec.msgs["markers"][-1].markers
        assert len([m for m in markers if m.ns == "obstacles"]) == 5
        assert custom.get_parameters("image_width", "image_height", "num_obstacles", "control_period") == \
            {"image_width": 64, "image_height": 48, "num_obstacles": 5, "control_period": 0.25}
        observations = _lockstep_run(custom, custom.cmd_vel, [twist(0.1), twist(0.0, 1.0), twist(0.1), twist()],
                                     period_ns=250_000_000)
        for observation in observations:
            image = observation["image_raw"]
            assert (image.width, image.height, image.step, len(image.data)) == (64, 48, 192, 64 * 48 * 3)
            assert image_to_array(image).shape == (48, 64, 3)
        info = observations[-1]["camera_info"]
        assert (info.width, info.height) == (64, 48)
        fx = (64 / 2) / math.tan(0.84 / 2)  # fx = (w/2) / tan(hfov/2), square pixels
        assert list(info.k) == pytest.approx([fx, 0, 31.5, 0, fx, 23.5, 0, 0, 1])
        assert list(info.p) == pytest.approx([fx, 0, 31.5, 0, 0, fx, 23.5, 0, 0, 0, 1, 0])
        # The vertical FOV follows from square pixels: tan(v/2) = (h/2) / fy.
        assert 2 * math.atan((48 / 2) / info.k[4]) == pytest.approx(2 * math.atan(math.tan(0.42) * 48 / 64))
        mark = custom.rec.mark()
        custom.reset()
        assert custom.rec.wait(lambda: len(custom.rec.msgs["markers"]) > mark["markers"])
        assert len([m for m in custom.rec.msgs["markers"][-1].markers if m.ns == "obstacles"]) == 5
    finally:
        code = custom.stop()
    assert code == 0, f"exit {code} on SIGINT\n" + custom.tail()


def test_full_size_frames_arrive_whole_once_per_command(ros: Ros, log_dir: Path) -> None:
    # A 640x480 rgb8 frame (921 600 bytes, far over one UDP datagram: Fast DDS fragments it) arrives
    # whole, with its stamp, once per lockstep command.
    large = Sim(ros, log_dir, "large", {"image_width": 640, "image_height": 480}, namespace="/large")
    try:
        large.wait_ready()
        observations = _lockstep_run(large, large.cmd_vel, [twist(0.1), twist(0.0, 1.0), twist(0.1)],
                                     period_ns=500_000_000)
        frames = [image_to_array(observation["image_raw"]) for observation in observations]
        assert all(frame.shape == (480, 640, 3) for frame in frames)
        assert all(len(observation["image_raw"].data) == 640 * 480 * 3 for observation in observations)
        assert not np.array_equal(frames[0], frames[1])  # the robot turned: a new frame, not a stale one
    finally:
        code = large.stop()
    assert code == 0, f"exit {code} on SIGINT\n" + large.tail()


def _free_run_arena(seed: int = 0, length: float = 0.3) -> int:
    """The first arena of ``seed`` in which the robot can drive ``length`` straight ahead."""
    cfg = ArenaConfig()
    clearance = cfg.obstacle_size * math.sqrt(2) / 2 + epuck.BODY_RADIUS + 0.03
    limit = cfg.half_size - epuck.BODY_RADIUS - 0.03
    for index in range(200):
        layout = generate_arena(cfg, seed, index)
        (x0, y0), c, s = layout.agent_xy, math.cos(layout.agent_yaw), math.sin(layout.agent_yaw)
        points = [(x0 + c * t, y0 + s * t) for t in np.linspace(0.0, length, 31)]
        if all(abs(x) < limit and abs(y) < limit and
               all(math.hypot(x - o.x, y - o.y) > clearance for o in layout.obstacles) for x, y in points):
            return index
    raise AssertionError("no free arena")


def test_realtime_mode_free_runs_and_the_watchdog_stops_the_robot(ros: Ros, log_dir: Path) -> None:
    rtf, camera_hz = 5.0, 10.0
    index = _free_run_arena()
    realtime = Sim(ros, log_dir, "realtime", {"mode": "realtime", "real_time_factor": rtf, "arena_index": index},
                   namespace="/rt")
    try:
        realtime.wait_ready(lockstep=False)
        rec = realtime.rec
        assert rec.wait(lambda: len(rec.msgs["image_raw"]) >= 5, 20.0), "no free-running images\n" + realtime.tail()

        # Without any command: frames at camera_hz per sim second, sim time at rtf x wall time.
        mark, wall_start = rec.mark(), time.monotonic()
        time.sleep(2.0)
        wall = time.monotonic() - wall_start
        images, clocks = rec.since("image_raw", mark), rec.since("clock", mark)
        rate = len(images) / wall
        nominal = camera_hz * rtf
        print(f"realtime: {rate:.1f} images per wall second (nominal {nominal:.0f})")
        assert 0.1 * nominal <= rate <= 1.5 * nominal, (rate, nominal)  # loose: shared CPUs
        stamps = [stamp_ns(m) for m in images]
        assert set(np.diff(stamps).tolist()) == {int(1e9 / camera_hz)}, stamps  # one frame per 0.1 sim s
        clock_stamps = [stamp_ns(m) for m in clocks]
        assert len(clock_stamps) >= 2 and clock_stamps == sorted(clock_stamps) and clock_stamps[-1] > clock_stamps[0]
        sim_per_wall = (stamps[-1] - stamps[0]) / 1e9 / wall
        assert sim_per_wall <= 1.5 * rtf, sim_per_wall

        # Watchdog: one forward command, then silence. The robot drives for 1 s of sim time, then stops.
        resting = rec.msgs["odom"][-1].pose.pose.position
        mark = rec.mark()
        realtime.cmd_vel.publish(twist(0.1))

        def moving(odom: Odometry) -> bool:
            return odom.twist.twist.linear.x > 0.05

        assert rec.wait(lambda: any(moving(o) for o in rec.msgs["odom"][mark["odom"]:])), \
            "the robot never moved\n" + realtime.tail()
        odoms = rec.since("odom", mark)
        first_moving = stamp_ns(next(o for o in odoms if moving(o)))
        assert rec.wait(lambda: stamp_ns(rec.msgs["odom"][-1]) >= first_moving + 3_000_000_000, 30.0)
        odoms = rec.since("odom", mark)
        moving_stamps = [stamp_ns(o) for o in odoms if moving(o)]
        driven = (moving_stamps[-1] - first_moving) / 1e9
        assert driven == pytest.approx(1.0, abs=0.15), moving_stamps  # the 1 s watchdog timeout
        stopped = [o for o in odoms if stamp_ns(o) >= first_moving + 1_400_000_000]
        assert len(stopped) >= 10
        # ~0 up to contact chatter: a resting e-puck's reported twist jitters by up to ~1.1 cm/s and
        # ~0.4 rad/s (measured in-process over 60 command phases in this arena), against 0.1 m/s moving.
        speeds = np.array([o.twist.twist.linear.x for o in stopped])
        yaw_rates = np.array([o.twist.twist.angular.z for o in stopped])
        assert np.abs(speeds).max() < 0.025 and np.abs(speeds).mean() < 0.008, speeds
        assert np.abs(yaw_rates).max() < 0.8, yaw_rates
        xs = [o.pose.pose.position.x for o in stopped]
        ys = [o.pose.pose.position.y for o in stopped]
        assert max(np.ptp(xs), np.ptp(ys)) < 0.005, (np.ptp(xs), np.ptp(ys))  # measured <= 1.8 mm
        distance = math.hypot(xs[-1] - resting.x, ys[-1] - resting.y)
        assert distance == pytest.approx(0.1 * 1.1, abs=0.03), distance  # 0.1 m/s for 1.1 s
        status = realtime.status()
        assert int(status.get("watchdog_stops", 0)) == 1, status
        assert realtime.proc.poll() is None
    finally:
        code = realtime.stop()
    # SIGINT lands during a realtime tick about one time in five: still a clean exit.
    assert code == 0, f"exit {code} on SIGINT\n" + realtime.tail()
