"""RosEnv's observation pairing (sar_agent.ros.pairing): by stamp, latest with pose_max_age, clock jumps (no ROS)."""

from __future__ import annotations

import subprocess
import sys
from collections import Counter

import numpy as np
import pytest

from sar_agent.ros.pairing import CLOCK_JUMP_BACK_SEC, EXACT, LATEST, MAX_PARTIAL, ObservationPairing

SEC = 1_000_000_000
POSE, VICTIM = (0.7, 0.6, 1.0), (-0.8, -0.7)


def image(value: int = 0) -> np.ndarray:
    return np.full((39, 52, 3), value, np.uint8)


def add_all(pairing: ObservationPairing, stamp: int, value: int = 0) -> None:
    pairing.add_robot_pose(stamp, POSE)
    pairing.add_victim(stamp, VICTIM)
    pairing.add_image(stamp, image(value))


def test_the_module_imports_no_ros() -> None:
    code = ("import sys, sar_agent.ros.pairing; "
            "print(sorted(m for m in sys.modules if m.split('.')[0] in ('rclpy', 'sensor_msgs', 'sar_sim')))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "[]"


def test_exact_sync_pairs_the_three_topics_of_one_stamp() -> None:
    pairing = ObservationPairing(EXACT, 0.5)
    pairing.add_image(2 * SEC, image(2))
    pairing.add_robot_pose(2 * SEC, POSE)
    pairing.add_victim(1 * SEC, VICTIM)  # another stamp: no observation yet
    assert pairing.latest is None and pairing.latest_stamp_ns == 0
    pairing.add_victim(2 * SEC, VICTIM)
    latest = pairing.latest
    assert latest is not None and latest.stamp_ns == 2 * SEC and latest.complete()
    assert (latest.robot_pose, latest.victim_xy, int(latest.image[0, 0, 0])) == (POSE, VICTIM, 2)
    assert pairing.latest_stamp_ns == 2 * SEC


def test_exact_sync_keeps_the_newest_and_drops_older_partial_sets() -> None:
    pairing = ObservationPairing(EXACT, 0.5)
    pairing.add_image(1 * SEC, image(1))  # its odometry never comes
    add_all(pairing, 3 * SEC, 3)
    add_all(pairing, 2 * SEC, 2)  # complete, but older than the newest: not taken
    assert pairing.latest.stamp_ns == 3 * SEC
    pairing.add_robot_pose(1 * SEC, POSE)
    pairing.add_victim(1 * SEC, VICTIM)
    assert pairing.latest.stamp_ns == 3 * SEC


def test_exact_sync_holds_a_bounded_number_of_partial_sets() -> None:
    pairing = ObservationPairing(EXACT, 0.5)
    for k in range(MAX_PARTIAL + 10):  # the victim topic went silent
        pairing.add_image(k, image())
        pairing.add_robot_pose(k, POSE)
    pairing.add_victim(9, VICTIM)  # the oldest stamps were dropped: they cannot complete any more
    assert pairing.latest is None
    pairing.add_victim(10, VICTIM)  # the oldest of the MAX_PARTIAL kept
    assert pairing.latest.stamp_ns == 10


def test_latest_sync_takes_each_frame_with_the_newest_poses() -> None:
    counters: Counter[str] = Counter()
    pairing = ObservationPairing(LATEST, 0.5, counters)
    pairing.add_image(1 * SEC, image())
    assert pairing.latest is None and counters["frames_without_pose"] == 1
    pairing.add_victim(0, VICTIM)  # a victim does not move: its pose holds however old
    pairing.add_robot_pose(10 * SEC, POSE)
    pairing.add_image(10 * SEC + SEC // 4, image(5))
    latest = pairing.latest
    assert latest.stamp_ns == 10 * SEC + SEC // 4 and latest.robot_pose == POSE and latest.victim_xy == VICTIM
    moved = (0.8, 0.6, 1.0)
    pairing.add_robot_pose(10 * SEC + SEC // 2, moved)
    pairing.add_image(10 * SEC + SEC // 8, image(6))  # older than the newest observation: not taken
    assert pairing.latest is latest
    pairing.add_image(10 * SEC + SEC // 2, image(7))
    assert pairing.latest.robot_pose == moved and int(pairing.latest.image[0, 0, 0]) == 7
    assert counters["frames_without_pose"] == 1 and counters["frames_with_stale_pose"] == 0


def test_latest_sync_drops_a_frame_whose_pose_is_older_than_pose_max_age() -> None:
    counters: Counter[str] = Counter()
    warnings: list[str] = []
    pairing = ObservationPairing(LATEST, 0.5, counters, warnings.append, pose_topic="/epuck/odom")
    pairing.add_victim(0, VICTIM)
    pairing.add_robot_pose(10 * SEC, POSE)
    pairing.add_image(10 * SEC + SEC // 2 + 1, image())  # just past pose_max_age, either way
    pairing.add_image(10 * SEC - SEC // 2 - 1, image())
    assert pairing.latest is None and counters["frames_with_stale_pose"] == 2
    assert warnings[0] == ("frame at 10.500 s dropped: the newest /epuck/odom is +0.500 s away (pose_max_age "
                           "0.5 s); are the camera, odometry and motion capture on one clock?")
    pairing.add_image(10 * SEC + SEC // 2, image())  # exactly pose_max_age: taken
    assert pairing.latest.stamp_ns == 10 * SEC + SEC // 2 and len(warnings) == 2


def test_latest_sync_needs_a_victim_pose_too() -> None:
    counters: Counter[str] = Counter()
    pairing = ObservationPairing(LATEST, 0.5, counters)
    pairing.add_robot_pose(SEC, POSE)
    pairing.add_image(SEC, image())
    assert pairing.latest is None and counters["frames_without_pose"] == 1


def test_a_clock_that_jumps_back_loses_the_world() -> None:
    counters: Counter[str] = Counter()
    pairing = ObservationPairing(EXACT, 0.5, counters)
    assert pairing.note_stamp("image_raw", 5 * SEC) and pairing.note_stamp("odom", 4 * SEC)
    # Back by less than CLOCK_JUMP_BACK_SEC: a late message, not a restart.
    late = 5 * SEC - int(CLOCK_JUMP_BACK_SEC * SEC)
    assert pairing.note_stamp("image_raw", late)
    assert pairing.newest_stamp_ns == 5 * SEC and not pairing.clock_jump and counters["clock_jumps"] == 0
    assert pairing.note_stamp("odom", 3 * SEC + SEC // 2)  # each topic against its own newest stamp
    assert not pairing.note_stamp("image_raw", late - 1)  # a simulator that restarted (its clock from 0)
    assert counters["clock_jumps"] == 1
    assert pairing.clock_jump == ("the clock of image_raw jumped back from 5.000 s to 4.500 s: "
                                  "the simulator restarted")
    assert pairing.newest_stamp_ns == 5 * SEC


def test_clear_forgets_the_world() -> None:
    pairing = ObservationPairing(LATEST, 0.5)
    pairing.add_victim(0, VICTIM)
    pairing.add_robot_pose(9 * SEC, POSE)
    pairing.note_stamp("image_raw", 9 * SEC)
    pairing.add_image(9 * SEC, image())
    pairing.note_stamp("image_raw", 0)
    assert pairing.latest is not None and pairing.clock_jump
    pairing.clear()
    assert pairing.latest is None and pairing.latest_stamp_ns == 0 and pairing.newest_stamp_ns == -1
    assert not pairing.clock_jump and pairing.note_stamp("image_raw", 0)  # a new clock from 0
    pairing.add_image(SEC, image())  # the lost world's poses are gone too
    assert pairing.latest is None


def test_sync_is_checked() -> None:
    with pytest.raises(ValueError, match="sync must be 'exact' or 'latest', got 'newest'"):
        ObservationPairing("newest", 0.5)
