"""The episode recorder under faults (no ROS processes): a full disk stops recording with one error
and leaves every finished episode readable; a broken-off episode leaves no file; a fresh run never
writes over an earlier bag."""

from __future__ import annotations

import errno
from pathlib import Path

import pytest
import yaml
from rosbags.rosbag2 import Reader

import sar_agent.bag.writer as bag_writer
from sar_agent.bag import RecordPolicy
from sar_agent.recording import EpisodeRecorder
from sar_msgs_py import names, qos

import bagtools

TOPICS = {names.TOPIC_ODOM: (names.TOPIC_ODOM, names.TYPE_NAMES[names.TOPIC_ODOM], qos.SENSOR_QOS)}


def recorder(folder: Path, errors: list[str]) -> EpisodeRecorder:
    return EpisodeRecorder(folder, RecordPolicy("all"), TOPICS, log_error=errors.append)


def episode(rec: EpisodeRecorder, index: int, steps: int = 5, end: bool = True) -> None:
    rec.begin_episode("train", index)
    for step in range(steps):
        ns = (index * 100 + step + 1) * 10**6
        rec.record(names.TOPIC_ODOM, bagtools.odometry(0.1 * step, 0.0, 0.0, ns), ns)
    if end:
        rec.end_episode()


def listed(folder: Path) -> list[str]:
    return yaml.safe_load((folder / "metadata.yaml").read_text())["rosbag2_bagfile_information"]["relative_file_paths"]


def count_messages(folder: Path) -> int:
    with Reader(folder) as reader:
        return sum(1 for _ in reader.messages())


def test_a_full_disk_stops_recording_with_one_error_and_keeps_the_finished_episodes(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    folder, errors = tmp_path / "bag", []
    rec = recorder(folder, errors)
    rec.start(append=False)
    episode(rec, 0)
    episode(rec, 1)

    def full(self, data) -> int:  # noqa: ANN001
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(bag_writer._Sink, "write", full)
    episode(rec, 2)  # the first write that reaches the disk fails (at the latest when the file ends)
    episode(rec, 3)
    rec.close()
    assert len(errors) == 1, errors
    assert errors[0].startswith("recording stopped from train episode 3 on: cannot write ")
    assert "no space left on the device of" in errors[0] and "on_record_error:=stop" in errors[0]
    assert rec.stopped_at == ("train", 2) and "no space left" in rec.failure
    monkeypatch.undo()
    assert listed(folder) == ["bag_0.mcap", "bag_1.mcap"]
    assert count_messages(folder) == 10  # the two finished episodes, in full


def test_a_broken_off_episode_leaves_no_file_and_its_rerun_takes_its_place(tmp_path: Path) -> None:
    folder, errors = tmp_path / "bag", []
    rec = recorder(folder, errors)
    rec.start(append=False)
    episode(rec, 0)
    episode(rec, 1, steps=3, end=False)
    rec.discard_episode()  # the world was lost mid-episode: it runs again
    episode(rec, 1)
    rec.close()
    assert not errors
    assert listed(folder) == ["bag_0.mcap", "bag_1.mcap"]
    assert sorted(p.name for p in folder.glob("*.mcap")) == ["bag_0.mcap", "bag_1.mcap"]
    assert count_messages(folder) == 10


def test_a_fresh_run_moves_an_earlier_bag_aside_and_a_resumed_one_appends(tmp_path: Path) -> None:
    folder, errors = tmp_path / "bag", []
    first = recorder(folder, errors)
    first.start(append=False)
    episode(first, 0)
    first.close()
    resumed = recorder(folder, errors)
    resumed.start(append=True)
    episode(resumed, 1)
    resumed.close()
    assert listed(folder) == ["bag_0.mcap", "bag_1.mcap"]
    fresh = recorder(folder, errors)
    fresh.start(append=False)
    episode(fresh, 0)
    fresh.close()
    assert listed(folder) == ["bag_0.mcap"] and count_messages(folder) == 5
    previous = folder.with_name("bag.previous")
    assert listed(previous) == ["bag_0.mcap", "bag_1.mcap"] and count_messages(previous) == 10
    assert not errors


def test_a_run_resumed_before_its_last_episodes_takes_their_files_back(tmp_path: Path) -> None:
    """Killed after episodes 2 and 3 were recorded but before their checkpoint, a run resumes at
    episode 2: their files are taken back, and each episode is in the bag once."""
    folder, errors = tmp_path / "bag", []
    first = recorder(folder, errors)
    first.start(append=False)
    for index in range(4):
        episode(first, index)
    first.close()
    assert len(listed(folder)) == 4
    resumed = recorder(folder, errors)
    resumed.start(True, "train", 2)
    assert listed(folder) == ["bag_0.mcap", "bag_1.mcap"]
    for index in (2, 3):
        episode(resumed, index)
    resumed.close()
    assert len(listed(folder)) == 4 and count_messages(folder) == 20
    assert sorted(p.name for p in folder.glob("*.mcap")) == sorted(listed(folder))
    again = recorder(folder, errors)
    again.start(True, "train", 4)  # resumed where the bag ends: nothing is taken back
    again.close()
    assert len(listed(folder)) == 4 and not errors
