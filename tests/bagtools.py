"""Synthetic but realistic sar runs for the bag tests.

Real ROS messages (sensor_msgs/Image rgb8 52x39, nav_msgs/Odometry, geometry_msgs/Twist and
PoseStamped, visualization_msgs/MarkerArray, diagnostic_msgs/DiagnosticArray agent records)
serialized with ``rclpy.serialization.serialize_message``, written with ``BagWriter`` the way
a recorder would: one file per episode, arena markers at the episode start, one message per
topic per control step at 2 Hz sim time, and the agent/episode record at the episode end.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("ROS_DOMAIN_ID", str(100 + os.getpid() % 100))

import numpy as np  # noqa: E402
from builtin_interfaces.msg import Time  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue  # noqa: E402
from geometry_msgs.msg import PoseStamped, Twist  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
from rclpy.serialization import serialize_message  # noqa: E402
from sensor_msgs.msg import Image  # noqa: E402
from visualization_msgs.msg import Marker, MarkerArray  # noqa: E402

from sar_agent.bag.writer import BagWriter, QosSpec, RecordPolicy, WriterConfig  # noqa: E402
from sar_msgs_py import names  # noqa: E402

STEP_NS = 500_000_000  # 2 Hz control steps in sim time
START_NS = 1_000_000_000
WIDTH, HEIGHT = 52, 39
ARENA_HALF = 1.0  # 2 m x 2 m arena centred on the odom origin

TOPIC_QOS: dict[str, QosSpec] = {
    names.TOPIC_IMAGE: QosSpec.sensor_data(),
    names.TOPIC_ODOM: QosSpec(),
    names.TOPIC_CMD_VEL: QosSpec(depth=1),
    names.TOPIC_VICTIM_POSE: QosSpec(),
    names.TOPIC_ARENA_MARKERS: QosSpec.latched(),
    names.TOPIC_AGENT_STEP: QosSpec(),
    names.TOPIC_AGENT_EPISODE: QosSpec(depth=100),
}
RECORDED = tuple(TOPIC_QOS)


@dataclass(frozen=True)
class EpisodeSpec:
    """The numbers a synthetic agent/episode record carries (what the report must echo)."""

    mode: str  # "train" | "eval" | "random"
    part: int
    episode: int
    steps: int
    success: bool
    epsilon: float
    arena_seed: int
    ret: float = 0.0
    loss: float = 0.0
    shift: str = ""  # the evaluation shift the episode ran under
    layout: str = "paper"  # where its victim and robot were placed


@dataclass
class WrittenRun:
    """What write_run put in the bag."""

    folder: Path
    episodes: list[EpisodeSpec]
    counts: dict[str, int] = field(default_factory=dict)  # absolute topic -> messages
    files: list[Path] = field(default_factory=list)
    max_steps: int = 0


def plan_run(n_train: int = 6, n_eval: int = 2, n_random: int = 1, per_part: int = 3,
             max_steps: int = 30, seed: int = 7) -> list[EpisodeSpec]:
    """A deterministic plan: training improves (shorter, more successes), then eval, random."""
    rng = np.random.default_rng(seed)
    low = max(1, min(8, max_steps // 2))  # shortest success
    out: list[EpisodeSpec] = []
    for i in range(n_train):
        success = bool(rng.random() < 0.3 + 0.6 * i / max(1, n_train - 1))
        steps = int(rng.integers(low, max_steps)) if success else max_steps
        eps = max(0.05, 1.0 - i / max(1, n_train - 1))
        out.append(EpisodeSpec("train", i // per_part, i, steps, success, round(eps, 4), 100 + i,
                               ret=round(float(rng.normal()), 3),
                               loss=round(float(rng.random()), 4)))
    for mode, count in (("eval", n_eval), ("random", n_random)):
        for i in range(count):
            success = mode == "eval" and i % 2 == 0
            steps = int(rng.integers(low, max_steps)) if success else max_steps
            out.append(EpisodeSpec(mode, 0, i, steps, success, 0.0 if mode == "eval" else 1.0,
                                   900 + i))
    return out


def stamp(ns: int) -> Time:
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def image(step: int, ns: int, rng: np.random.Generator) -> Image:
    """A plausible camera frame: sky/wall band, floor gradient, a red victim blob, noise."""
    rows = np.linspace(0.0, 1.0, HEIGHT)[:, None]
    frame = np.zeros((HEIGHT, WIDTH, 3), np.float64)
    frame[...] = np.where(rows < 0.45, 200.0, 90.0 + 80.0 * rows)[..., None]
    cx = int((step * 3) % WIDTH)
    frame[16:24, max(0, cx - 3):cx + 3] = (200.0, 30.0, 30.0)
    frame += rng.normal(0.0, 3.0, frame.shape)
    data = np.clip(frame, 0, 255).astype(np.uint8)
    msg = Image(height=HEIGHT, width=WIDTH, encoding="rgb8", is_bigendian=0, step=WIDTH * 3)
    msg.header.stamp = stamp(ns)
    msg.header.frame_id = names.FRAME_CAMERA_OPTICAL
    msg.data = data.tobytes()
    return msg


def odometry(x: float, y: float, yaw: float, ns: int) -> Odometry:
    msg = Odometry()
    msg.header.stamp = stamp(ns)
    msg.header.frame_id = names.FRAME_ODOM
    msg.child_frame_id = names.FRAME_BASE
    msg.pose.pose.position.x, msg.pose.pose.position.y = x, y
    msg.pose.pose.orientation.z, msg.pose.pose.orientation.w = math.sin(yaw / 2), math.cos(yaw / 2)
    msg.twist.twist.linear.x = 0.1
    return msg


def twist(action: int) -> Twist:
    msg = Twist()
    msg.linear.x = 0.1 if action == 0 else 0.0
    msg.angular.z = (0.0, 1.0, -1.0)[action]
    return msg


def victim_pose(x: float, y: float, ns: int) -> PoseStamped:
    msg = PoseStamped()
    msg.header.stamp = stamp(ns)
    msg.header.frame_id = names.FRAME_ODOM
    msg.pose.position.x, msg.pose.position.y = x, y
    msg.pose.orientation.w = 1.0
    return msg


def _marker(ns: str, ident: int, kind: int, x: float, y: float, sx: float, sy: float,
            when: int, yaw: float = 0.0) -> Marker:
    m = Marker(ns=ns, id=ident, type=kind, action=Marker.ADD)
    m.header.stamp = stamp(when)
    m.header.frame_id = names.FRAME_ODOM
    m.pose.position.x, m.pose.position.y, m.pose.position.z = x, y, 0.05
    m.pose.orientation.z, m.pose.orientation.w = math.sin(yaw / 2), math.cos(yaw / 2)
    m.scale.x, m.scale.y, m.scale.z = sx, sy, 0.1
    m.color.r, m.color.g, m.color.b, m.color.a = 0.5, 0.4, 0.3, 1.0
    return m


def arena(seed: int, ns: int) -> tuple[MarkerArray, tuple[float, float]]:
    """4 walls, 20 boxes and a victim cylinder; returns the markers and the victim position."""
    rng = np.random.default_rng(seed)
    t = 0.02
    walls = [(0.0, ARENA_HALF, 2.0, t), (0.0, -ARENA_HALF, 2.0, t),
             (ARENA_HALF, 0.0, t, 2.0), (-ARENA_HALF, 0.0, t, 2.0)]
    markers = [_marker("walls", i, Marker.CUBE, x, y, sx, sy, ns) for i, (x, y, sx, sy)
               in enumerate(walls)]
    for i in range(20):
        x, y = rng.uniform(-0.85, 0.85, 2)
        markers.append(_marker("obstacles", i, Marker.CUBE, float(x), float(y), 0.1, 0.1, ns,
                               yaw=float(rng.uniform(0, math.pi))))
    victim = (float(rng.uniform(0.4, 0.8)), float(rng.uniform(0.4, 0.8)))
    markers.append(_marker("victim", 0, Marker.CYLINDER, *victim, 0.08, 0.08, ns))
    return MarkerArray(markers=markers), victim


def _record(status_name: str, values: dict[str, str], ns: int) -> DiagnosticArray:
    msg = DiagnosticArray()
    msg.header.stamp = stamp(ns)
    status = DiagnosticStatus(level=DiagnosticStatus.OK, name=status_name,
                              hardware_id=names.AGENT_NODE_NAME)
    status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
    msg.status = [status]
    return msg


def step_record(spec: EpisodeSpec, step: int, action: int, q: Sequence[float], dist: float,
                ns: int) -> DiagnosticArray:
    values = {"mode": spec.mode, "episode": str(spec.episode), "step": str(step),
              "action": str(action), "reward": "-0.01", "epsilon": repr(spec.epsilon),
              "q_values": ",".join(f"{v:.4f}" for v in q), "distance": f"{dist:.4f}", "robot": ""}
    assert tuple(values) == names.STEP_KEYS
    return _record(names.STEP_STATUS_NAME, values, ns)


def episode_record(spec: EpisodeSpec, ns: int) -> DiagnosticArray:
    values = {"mode": spec.mode, "part": str(spec.part), "episode": str(spec.episode),
              "steps": str(spec.steps), "success": "1" if spec.success else "0",
              "return": repr(spec.ret), "epsilon": repr(spec.epsilon), "loss": repr(spec.loss),
              "arena_seed": str(spec.arena_seed), "arena_index": str(spec.arena_seed % 5),
              "steps_per_second": "123.4", "wall_time": "12.5", "shift": spec.shift, "robot": "",
              "layout": spec.layout}
    assert tuple(values) == names.EPISODE_KEYS
    return _record(names.EPISODE_STATUS_NAME, values, ns)


class EpisodeWriter:
    """Writes the messages of episodes into an open BagWriter (one file per episode)."""

    def __init__(self, bag: BagWriter, policy: RecordPolicy, seed: int = 3) -> None:
        self.bag, self.policy = bag, policy
        self.rng = np.random.default_rng(seed)
        self.now = START_NS
        self.counts: dict[str, int] = {}

    def put(self, topic: str, msg: object, spec: EpisodeSpec) -> None:
        if not self.policy.records(topic, spec.episode, spec.mode != "train"):
            return
        self.bag.write(topic, serialize_message(msg), self.now)
        name = f"/{topic}"
        self.counts[name] = self.counts.get(name, 0) + 1

    def start(self, spec: EpisodeSpec) -> tuple[float, float]:
        markers, victim = arena(spec.arena_seed, self.now)
        self.put(names.TOPIC_ARENA_MARKERS, markers, spec)
        return victim

    def step(self, spec: EpisodeSpec, k: int, victim: tuple[float, float]) -> None:
        frac = (k + 1) / spec.steps
        x, y = -0.7 + frac * (victim[0] + 0.7), -0.7 + frac * (victim[1] + 0.7)
        if not spec.success:
            x, y = -0.7 + 0.3 * math.sin(frac * 6), -0.7 + 0.3 * frac
        action = k % 3
        self.put(names.TOPIC_IMAGE, image(k, self.now, self.rng), spec)
        self.put(names.TOPIC_CMD_VEL, twist(action), spec)
        self.now += STEP_NS // 2
        self.put(names.TOPIC_ODOM, odometry(x, y, 0.7, self.now), spec)
        self.put(names.TOPIC_VICTIM_POSE, victim_pose(*victim, self.now), spec)
        dist = math.hypot(victim[0] - x, victim[1] - y)
        self.put(names.TOPIC_AGENT_STEP,
                 step_record(spec, k, action, (0.1 * k, -0.2, 0.3), dist, self.now), spec)
        self.now += STEP_NS - STEP_NS // 2

    def episode(self, spec: EpisodeSpec) -> None:
        victim = self.start(spec)
        for k in range(spec.steps):
            self.step(spec, k, victim)
        self.put(names.TOPIC_AGENT_EPISODE, episode_record(spec, self.now), spec)
        self.now += STEP_NS


def add_topics(bag: BagWriter, topics: Iterable[str] = RECORDED) -> None:
    for topic in topics:
        bag.add_topic(topic, names.TYPE_NAMES[topic], TOPIC_QOS[topic])


def write_run(folder: Path, specs: Sequence[EpisodeSpec] | None = None,
              policy: RecordPolicy = RecordPolicy("all"),
              config: WriterConfig = WriterConfig(flush_interval_s=None, fsync=False),
              ) -> WrittenRun:
    """A finished run: one file per episode, labelled ``<mode> <episode>``."""
    specs = list(specs if specs is not None else plan_run())
    run = WrittenRun(folder, specs, max_steps=max(s.steps for s in specs))
    with BagWriter(config) as bag:
        bag.open(folder)
        add_topics(bag)
        writer = EpisodeWriter(bag, policy)
        for spec in specs:
            run.files.append(bag.begin_file(f"{spec.mode} {spec.episode}"))
            writer.episode(spec)
            bag.end_file()
        run.counts = dict(writer.counts)
    return run
