"""The committed sample bag (bags/sample, recorded by sar_launch.py: 2 short training episodes and
4 evaluation episodes of the `strong` checkpoint) opens in an independent reader, stays small,
and bag_report's tables agree with the agent/episode records read by that reader."""

from __future__ import annotations

import json
from pathlib import Path

from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

from sar_agent.bag import report

SAMPLE = Path(__file__).resolve().parents[2] / "bags" / "sample"


def episode_records() -> list[dict[str, str]]:
    typestore = get_typestore(Stores.ROS2_JAZZY)
    records = []
    with Reader(SAMPLE) as reader:
        connections = [c for c in reader.connections if c.topic == "/agent/episode"]
        for connection, _, raw in reader.messages(connections=connections):
            msg = typestore.deserialize_cdr(raw, connection.msgtype)
            records.append({kv.key: kv.value for kv in msg.status[0].values})
    return records


def test_sample_is_small_and_fully_decodable() -> None:
    assert sum(f.stat().st_size for f in SAMPLE.glob("*.mcap")) < 5_000_000
    typestore = get_typestore(Stores.ROS2_JAZZY)
    with Reader(SAMPLE) as reader:
        topics = {c.topic for c in reader.connections}
        for connection, _, raw in reader.messages():
            typestore.deserialize_cdr(raw, connection.msgtype)
    assert {"/image_raw", "/odom", "/victim_pose", "/cmd_vel", "/arena_markers", "/agent/step",
            "/agent/episode"} <= topics


def test_bag_report_tables_match_the_recorded_episode_records(tmp_path: Path) -> None:
    assert report.main([str(SAMPLE), "--episodes-per-part", "2", "--out", str(tmp_path)]) == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    records = episode_records()
    evaluation = [r for r in records if r["mode"] == "eval"]
    training = [r for r in records if r["mode"] == "train"]
    assert len(evaluation) == 4 and len(training) == 2
    successes = [int(r["steps"]) for r in evaluation if r["success"] == "1"]
    row = next(r for r in summary["table2"] if r["mode"] == "eval")
    assert row["episodes"] == len(evaluation)
    assert row["success_rate"] == len(successes) / len(evaluation)
    assert row["average_steps"] == sum(int(r["steps"]) for r in evaluation) / len(evaluation)
    assert row["minimum_steps"] == min(successes)
    assert summary["table1"][0]["episodes"] == len(training)
