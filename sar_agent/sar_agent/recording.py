"""Episode recorder: what the agent sees and sends, one rosbag2 MCAP file per episode.

The ROS adapter around the pure ``sar_agent.bag`` writer: it serializes messages with rclpy's own
CDR serialization and hands the bytes over. Thread-safe: the executor thread records what comes
in, the training thread records what goes out and opens and closes the files.
"""

from __future__ import annotations

import shutil
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message

from sar_agent.atomic import WriteError, explain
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


class RecordingFailed(OSError):
    """Recording stopped on a failed write, and the run was asked to stop with it (on_record_error:=stop)."""


CONTINUE, STOP = "continue", "stop"  # what a failed bag write does to the run: recording stops, or the run too


def _episode_of(label: str, mode: str) -> int:
    """The episode of a file label "<mode> <episode>" (EpisodeRecorder.begin_episode); -1 for another mode."""
    label_mode, _, episode = label.partition(" ")
    return int(episode) if label_mode == mode and episode.isdigit() else -1


class EpisodeRecorder:
    """``topics``: role (sar's topic name, what ``record`` is called with) -> (topic name, type name,
    offered QoS), so a robot's own topics (``/camera/image_color``, TwistStamped) are recorded as
    they are on its graph; ``resolve`` expands relative names (the node's namespace).

    ``start`` opens the bag: a resumed run continues it, a fresh one starts it afresh (an earlier
    bag in the folder is moved to ``<folder>.previous``). Recording failure is not training
    failure: a write that fails (a full disk, no permission) logs one error naming the file, the
    free space and the remedy, and recording stops; ``failure`` and ``stopped_at`` say what and
    where, for the run summary.
    """

    def __init__(self, folder: Path, policy: RecordPolicy, topics: dict[str, tuple[str, str, QoSProfile]],
                 resolve: Any = lambda name: name, log_error: Callable[[str], None] = print) -> None:
        self.policy = policy
        self.folder = folder
        self.failure: str = ""  # why recording stopped ('' while it records)
        self.stopped_at: tuple[str, int] | None = None  # (mode, episode) of the first episode not recorded
        self._log_error = log_error
        self._lock = threading.Lock()
        self._writer: BagWriter | None = None
        self._episode: int | None = None
        self._mode = ""
        self._is_eval = False
        self._topics = {**topics, **AGENT_TOPICS}
        self._names = {role: resolve(name) for role, (name, _, _) in self._topics.items()}

    def start(self, append: bool, mode: str = "", first_episode: int = 0) -> None:
        """Opens the bag (once): ``append`` for a run that resumed at ``first_episode`` of ``mode``,
        else afresh. Resumed, the files of that mode's episodes from ``first_episode`` on at the
        bag's end are taken back: they run again (written before a crash, after the checkpoint)."""
        with self._lock:
            if self.policy.mode == "off" or self._writer is not None or self.failure:
                return
            try:
                if not append and self.folder.is_dir() and any(self.folder.iterdir()):
                    previous = self.folder.with_name(self.folder.name + ".previous")
                    shutil.rmtree(previous, ignore_errors=True)
                    self.folder.rename(previous)
                writer = BagWriter()
                writer.open(self.folder, append=True)
                for role, (_, type_name, profile) in self._topics.items():
                    writer.add_topic(self._names[role], type_name, qos_spec(profile))
                self._writer = writer
                if append and mode:
                    writer.remove_trailing(lambda label: _episode_of(label, mode) >= first_episode)
            except OSError as error:
                self._fail(error, self.folder / "metadata.yaml")

    def begin_episode(self, mode: str, episode: int) -> None:
        with self._lock:
            self._mode, self._episode = mode, episode
            if self._writer is None:
                return
            # Validation episodes inside a training run are thinned like training ones.
            self._is_eval = mode not in ("train", "validate")
            self._guarded(lambda writer: (writer.end_file(), writer.begin_file(label=f"{mode} {episode}")))

    def record(self, topic: str, msg: Any, stamp_ns: int) -> None:
        with self._lock:
            if self._writer is None or self._episode is None:
                return
            if not self.policy.records(topic, self._episode, self._is_eval):
                return
            self._guarded(lambda writer: writer.write(self._names[topic], serialize_message(msg), stamp_ns))

    def end_episode(self) -> None:
        with self._lock:
            self._guarded(lambda writer: writer.end_file())  # finished, closed, listed in metadata.yaml
            self._episode = None

    def discard_episode(self, mode: str | None = None, episode: int | None = None) -> None:
        """The episode broke off and runs again: its file is dropped (never listed, deleted). With
        ``mode`` and ``episode``, that episode's, under way or finished (several robots: a round
        that broke off runs again whole, the episodes it had finished too)."""
        with self._lock:
            if episode is not None and (self._episode != episode or self._mode != mode):
                self._guarded(lambda writer: writer.remove_file(f"{mode} {episode}"))
                return
            self._guarded(lambda writer: writer.discard_file())
            self._episode = None

    def close(self) -> None:
        with self._lock:
            self._guarded(lambda writer: writer.close())
            self._writer = None

    def _guarded(self, action: Callable[[BagWriter], Any]) -> None:
        """``action(writer)``; a failed write stops recording (the run goes on) with one error line."""
        if self._writer is None:
            return
        try:
            action(self._writer)
        except OSError as error:
            current = self._writer.current_file or self.folder / "metadata.yaml"
            self._writer.abandon()
            self._writer = None
            self._fail(error, Path(error.filename) if error.filename else current)

    def _fail(self, error: OSError, path: Path) -> None:
        explained = error if isinstance(error, WriteError) else explain(error, path)
        self.failure = str(explained)
        if self._episode is not None:
            self.stopped_at = (self._mode, self._episode)
        where = f" from {self._mode} episode {self._episode + 1} on" if self._episode is not None else ""
        self._log_error(f"recording stopped{where}: {explained}; the run goes on without bags "
                        "(on_record_error:=stop stops it instead)")
