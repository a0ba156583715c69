"""Recording through the real graph: sim_node + agent_node processes write a rosbag2 bag that an
independent reader decodes in full, and whose bag_report numbers equal the run's own training log
(tests/integration/test_fault_injection.py: what a bag holds after the agent was SIGKILLed)."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

pytestmark = pytest.mark.ros
ROOT = Path(__file__).resolve().parents[2]
BIN = Path(sys.executable).parent
RECORDED = {"/image_raw", "/odom", "/victim_pose", "/cmd_vel", "/arena_markers", "/agent/step", "/agent/episode"}


def launch(mode: str, out: Path, bag: Path, *params: str) -> subprocess.Popen:
    # No respawn: what a crash leaves is the subject here (tests/integration/test_fault_injection.py respawns).
    args = [sys.executable, str(ROOT / "launch_scripts" / "sar_launch.py"), mode, "--output-dir", str(out),
            "--max-restarts", "0", "-p", f"bag_dir:={bag}"]
    for param in params:
        args += ["-p", param]
    return subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=ROOT)


@pytest.fixture(scope="module")
def recorded_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    root = tmp_path_factory.mktemp("recorded")
    out, bag = root / "run", root / "bag"
    process = launch("train", out, bag, "episodes:=3", "episodes_per_part:=2", "max_steps:=40",
                     "learning_starts:=20", "record:=all")
    output, _ = process.communicate(timeout=240)
    assert process.returncode == 0, output
    return out, bag


def test_rosbags_decodes_every_message_of_every_topic(recorded_run: tuple[Path, Path]) -> None:
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    _, bag = recorded_run
    metadata = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert metadata["storage_identifier"] == "mcap" and len(metadata["relative_file_paths"]) == 3
    typestore = get_typestore(Stores.ROS2_JAZZY)
    counts: dict[str, int] = {}
    with Reader(bag) as reader:
        for connection, _, raw in reader.messages():
            typestore.deserialize_cdr(raw, connection.msgtype)
            counts[connection.topic] = counts.get(connection.topic, 0) + 1
    assert RECORDED <= set(counts), counts
    # Lockstep: one image, odom and victim pose per step plus one at each reset; 3 agent/episode.
    steps = sum(int(row["steps"]) for row in csv.DictReader((recorded_run[0] / "episodes.csv").open()))
    assert counts["/image_raw"] == counts["/odom"] == counts["/victim_pose"] == steps + 3
    assert counts["/cmd_vel"] == counts["/agent/step"] == steps
    assert counts["/agent/episode"] == 3


def test_bag_report_numbers_equal_the_training_log(recorded_run: tuple[Path, Path], tmp_path: Path) -> None:
    out, bag = recorded_run
    result = subprocess.run([str(BIN / "bag_report"), str(bag), "--episodes-per-part", "2", "--out",
                             str(tmp_path)], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    summary = json.loads((tmp_path / "summary.json").read_text())
    log = list(csv.DictReader((out / "episodes.csv").open()))
    training = json.loads((out / "episodes_summary.json").read_text())["table1"]
    table1 = summary["table1"]
    assert len(table1) == len(training) == 2
    for from_bag, from_log in zip(table1, training):
        assert from_bag["episodes"] == from_log["episodes"]
        assert from_bag["success_rate"] == pytest.approx(from_log["success_rate"])
    episodes = [e for e in summary["episodes"] if e["mode"] == "train"]
    assert [e["steps"] for e in episodes] == [int(row["steps"]) for row in log]
    assert [bool(e["success"]) for e in episodes] == [row["success"] == "True" for row in log]
    for figure in ("finishing_steps.png", "epsilon.png", "trajectories.png", "camera_strip.png"):
        assert (tmp_path / figure).stat().st_size > 1000


def test_record_off_on_the_command_line_records_nothing(tmp_path: Path) -> None:
    # `-p record:=off` reaches the node as YAML boolean false; it must mean "off", not crash.
    result = subprocess.run([str(BIN / "agent_node"), "--ros-args", "-p", "record:=off", "-p", "mode:=random",
                             "-p", "eval_episodes:=0", "-p", f"output_dir:={tmp_path / 'run'}",
                             "-p", f"bag_dir:={tmp_path / 'bag'}"], capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stdout + result.stderr
    assert not (tmp_path / "bag").exists()
