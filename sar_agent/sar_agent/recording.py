"""Episode recorder: what the agent sees and sends, one rosbag2 MCAP file per episode.

The ROS adapter around the pure ``sar_agent.bag`` writer: it serializes messages with rclpy's own
CDR serialization and hands the bytes over. Thread-safe: the executor thread records what comes
in, the training thread records what goes out and opens and closes the files.
"""

from __future__ import annotations

import threading
from pathlib import Path
from typing import Any

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message

from sar_agent.bag import BagWriter, QosSpec, RecordPolicy
from sar_msgs_py import names, qos

# The agent's own outputs, recorded beside what its env taps (ros_env.recorded_topics).
AGENT_TOPICS: dict[str, tuple[str, str, QoSProfile]] = {
    topic: (topic, names.TYPE_NAMES[topic], qos.AGENT_STATE_QOS)
    for topic in (names.TOPIC_AGENT_STEP, names.TOPIC_AGENT_EPISODE)
}


def qos_spec(profile: QoSProfile) -> QosSpec:
    return QosSpec(history="keep_all" if profile.history == HistoryPolicy.KEEP_ALL else "keep_last",
                   depth=int(profile.depth),
                   reliability="best_effort" if profile.reliability == ReliabilityPolicy.BEST_EFFORT
                   else "reliable",
                   durability="transient_local" if profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
                   else "volatile")


class EpisodeRecorder:
    """``topics``: role (sar's topic name, what ``record`` is called with) -> (topic name, type name,
    offered QoS), so a robot's own topics (``/camera/image_color``, TwistStamped) are recorded as
    they are on its graph; ``resolve`` expands relative names (the node's namespace)."""

    def __init__(self, folder: Path, policy: RecordPolicy, topics: dict[str, tuple[str, str, QoSProfile]],
                 resolve: Any = lambda name: name) -> None:
        self.policy = policy
        self.folder = folder
        self._lock = threading.Lock()
        self._writer: BagWriter | None = None
        self._episode: int | None = None
        self._is_eval = False
        topics = {**topics, **AGENT_TOPICS}
        self._names = {role: resolve(name) for role, (name, _, _) in topics.items()}
        if policy.mode == "off":
            return
        self._writer = BagWriter()
        self._writer.open(folder, append=True)  # a resumed run continues its bag
        for role, (_, type_name, profile) in topics.items():
            self._writer.add_topic(self._names[role], type_name, qos_spec(profile))

    def begin_episode(self, mode: str, episode: int) -> None:
        with self._lock:
            if self._writer is None:
                return
            self._writer.end_file()  # an episode that never ended (an exception) is closed as it is
            # Validation episodes inside a training run are thinned like training ones.
            self._episode, self._is_eval = episode, mode not in ("train", "validate")
            self._writer.begin_file(label=f"{mode} {episode}")

    def record(self, topic: str, msg: Any, stamp_ns: int) -> None:
        with self._lock:
            if self._writer is None or self._episode is None:
                return
            if not self.policy.records(topic, self._episode, self._is_eval):
                return
            self._writer.write(self._names[topic], serialize_message(msg), stamp_ns)

    def end_episode(self) -> None:
        with self._lock:
            if self._writer is not None:
                self._writer.end_file()  # finished, closed, listed in metadata.yaml
            self._episode = None

    def close(self) -> None:
        with self._lock:
            if self._writer is not None:
                self._writer.close()
                self._writer = None
