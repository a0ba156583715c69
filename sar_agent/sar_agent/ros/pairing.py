"""Observations paired from three topics: the camera's image, the robot's odometry and the victim's
pose (pure: no ROS, so it is unit-tested without it).

How an observation is assembled. exact: the image, odom and victim pose of one stamp (lockstep,
where the simulator stamps all three with its step). latest: each image with the newest poses
(a real robot, whose camera, driver and motion capture stamp on their own clocks).
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

EXACT, LATEST = "exact", "latest"
# A topic's stamps going back by more than this: its publisher restarted (a new simulator's clock
# starts at 0), and the episode under way is lost.
CLOCK_JUMP_BACK_SEC = 0.5
MAX_PARTIAL = 64  # exact sync: stamps kept waiting for their other topics (a topic went silent)

Pose = tuple[float, float, float]  # x, y, yaw
XY = tuple[float, float]


@dataclass
class StampedObservation:
    stamp_ns: int
    image: np.ndarray | None = None
    robot_pose: Pose | None = None
    victim_xy: XY | None = None

    def complete(self) -> bool:
        return self.image is not None and self.robot_pose is not None and self.victim_xy is not None


class ObservationPairing:
    """The newest complete observation (``latest``) of the messages fed in, in arrival order.

    Counts in ``counters`` (shared with the env, whose status reports them): ``clock_jumps``,
    and in latest sync ``frames_without_pose`` and ``frames_with_stale_pose``.
    """

    def __init__(self, sync: str, pose_max_age: float, counters: Counter[str] | None = None,
                 warn: Callable[[str], None] = lambda _line: None, pose_topic: str = "odom") -> None:
        if sync not in (EXACT, LATEST):
            raise ValueError(f"sync must be '{EXACT}' or '{LATEST}', got '{sync}'")
        self.sync = sync
        self.pose_max_age = pose_max_age  # s: latest sync takes no robot pose further than this from the image's
        self.counters: Counter[str] = counters if counters is not None else Counter()
        self._warn = warn  # says why a frame was dropped for a stale pose (the ROS side: a throttled log)
        self._pose_topic = pose_topic  # named in that warning
        self.clear()

    def clear(self) -> None:
        """Forgets the world: its partial observations, poses and clocks (a reconnect)."""
        self._partial: dict[int, StampedObservation] = {}
        self.latest: StampedObservation | None = None
        self._latest_pose: tuple[int, Pose] | None = None  # latest sync: (stamp, pose)
        self._latest_victim: XY | None = None
        self.newest_stamp_ns = -1  # of any observation message: where a manual reset starts after
        self._newest_by_topic: dict[str, int] = {}  # to notice a publisher whose clock restarted
        self.clock_jump = ""  # what noticed it, until clear()

    @property
    def latest_stamp_ns(self) -> int:
        return self.latest.stamp_ns if self.latest is not None else 0

    def note_stamp(self, topic: str, stamp_ns: int) -> bool:
        """Notes a message's stamp; False (and the world counts as lost) if its topic's clock went back."""
        newest = self._newest_by_topic.get(topic, -1)
        if newest - stamp_ns > CLOCK_JUMP_BACK_SEC * 1e9:
            self.counters["clock_jumps"] += 1
            self.clock_jump = (f"the clock of {topic} jumped back from {newest / 1e9:.3f} s to "
                               f"{stamp_ns / 1e9:.3f} s: the simulator restarted")
            return False
        self._newest_by_topic[topic] = max(newest, stamp_ns)
        self.newest_stamp_ns = max(self.newest_stamp_ns, stamp_ns)
        return True

    def add_image(self, stamp_ns: int, image: np.ndarray) -> None:
        if self.sync == EXACT:
            return self._store(stamp_ns, image=image)
        if self._latest_pose is None or self._latest_victim is None:
            self.counters["frames_without_pose"] += 1
            return
        pose_stamp, pose = self._latest_pose
        if abs(stamp_ns - pose_stamp) > self.pose_max_age * 1e9:
            self.counters["frames_with_stale_pose"] += 1
            self._warn(f"frame at {stamp_ns / 1e9:.3f} s dropped: the newest {self._pose_topic} is "
                       f"{(stamp_ns - pose_stamp) / 1e9:+.3f} s away (pose_max_age {self.pose_max_age} s); "
                       "are the camera, odometry and motion capture on one clock?")
            return
        if self.latest is None or stamp_ns > self.latest.stamp_ns:
            self.latest = StampedObservation(stamp_ns, image, pose, self._latest_victim)

    def add_robot_pose(self, stamp_ns: int, pose: Pose) -> None:
        if self.sync == EXACT:
            self._store(stamp_ns, robot_pose=pose)
        else:
            self._latest_pose = (stamp_ns, pose)

    def add_victim(self, stamp_ns: int, xy: XY) -> None:
        if self.sync == EXACT:
            self._store(stamp_ns, victim_xy=xy)
        else:  # a victim does not move: its newest pose holds, however old (a latched or slow publisher)
            self._latest_victim = xy

    def _store(self, stamp_ns: int, **fields: object) -> None:
        """exact sync: an observation is complete once all three topics of its stamp are in."""
        observation = self._partial.setdefault(stamp_ns, StampedObservation(stamp_ns))
        for name, value in fields.items():
            setattr(observation, name, value)
        if observation.complete() and (self.latest is None or stamp_ns > self.latest.stamp_ns):
            self.latest = observation
            # Older partial sets can never complete usefully any more.
            self._partial = {s: o for s, o in self._partial.items() if s > stamp_ns}
        elif len(self._partial) > MAX_PARTIAL:  # a topic went silent: do not grow without bound
            self._partial.pop(min(self._partial))
