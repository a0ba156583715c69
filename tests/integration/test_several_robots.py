"""Several robots, one learner, through the real processes: ``sar_launch.py --robots 2`` starts two
simulators in namespaces and one agent that steps both. The run is deterministic, and a simulator
SIGKILLed mid-run costs its round, not the run.
"""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
from procs import children
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

from sar_agent.checkpoint import load_checkpoint

pytestmark = pytest.mark.ros

ROOT = Path(__file__).resolve().parents[2]
LAUNCHER = ROOT / "launch_scripts" / "sar_launch.py"
RUN = ("-p", "episodes_per_part:=4", "-p", "round_episodes:=2", "-p", "max_steps:=30", "-p", "learning_starts:=20",
       "-p", "preset:=strong", "-p", "observation_timeout:=2.0", "-p", "service_timeout:=6.0", "-p", "record:=off")
WALL_TIME_COLUMNS = {"steps_per_second", "wall_time"}
TYPESTORE = get_typestore(Stores.ROS2_JAZZY)


def launch(out: Path, episodes: int, *params: str) -> subprocess.Popen:
    args = [sys.executable, str(LAUNCHER), "train", "--robots", "2", "--output-dir", str(out), "--respawn-delay", "1",
            "-p", f"episodes:={episodes}", *RUN, *params]
    log = (out.parent / f"{out.name}.log").open("w")
    return subprocess.Popen(args, stdout=log, stderr=subprocess.STDOUT, cwd=out.parent)


def rows(out: Path) -> list[dict[str, str]]:
    with (out / "episodes.csv").open() as handle:
        return [{k: v for k, v in row.items() if k not in WALL_TIME_COLUMNS} for row in csv.DictReader(handle)]


def finish(process: subprocess.Popen, out: Path, timeout: float) -> str:
    try:
        code = process.wait(timeout)
    except subprocess.TimeoutExpired:
        process.send_signal(signal.SIGINT)
        process.wait(30)
        code = None
    log = (out.parent / f"{out.name}.log").read_text()
    assert code == 0, log[-6000:]
    return log


def test_two_simulators_one_agent_run_the_same_episodes_twice(tmp_path: Path) -> None:
    runs = [tmp_path / "a", tmp_path / "b"]
    for out in runs:
        out.mkdir()
        log = finish(launch(out, 6), out, 180)
    assert "[robot0.sar_sim]: sar_sim ready" in log and "[robot1.sar_sim]: sar_sim ready" in log
    first, second = rows(runs[0]), rows(runs[1])
    assert first == second and len(first) == 6
    assert [row["robot"] for row in first] == ["0", "1", "0", "1", "0", "1"]
    weights = [load_checkpoint(out / "checkpoint.pt")["learner"]["online"] for out in runs]
    assert all(torch.equal(weights[0][k], weights[1][k]) for k in weights[0])


def test_a_killed_simulator_costs_its_round_and_comes_back(tmp_path: Path) -> None:
    out = tmp_path / "run"
    out.mkdir()
    bag = tmp_path / "bag"
    process = launch(out, 16, "-p", "record:=all", "-p", f"bag_dir:={bag}")
    killed = False
    deadline = time.monotonic() + 240
    while process.poll() is None and time.monotonic() < deadline and not killed:
        csv_file = out / "episodes.csv"
        if csv_file.exists() and len(csv_file.read_text().splitlines()) - 1 >= 2:
            time.sleep(0.3)  # into the next round
            pids = children(process.pid, "sim_node", "__ns:=/robot1")
            if pids:
                os.kill(pids[0], signal.SIGKILL)
                killed = True
        time.sleep(0.05)
    log = finish(process, out, 240)
    assert killed
    assert "sim_node /robot1 exited with code -9" in log
    assert [int(row["episode"]) for row in rows(out)] == list(range(16))
    assert "robot 1 (/robot1) lost" in log and "robot 1 (/robot1) back after" in log, log[-6000:]
    interruptions = json.loads((out / "episodes_summary.json").read_text())["faults"]["interruptions"]
    assert interruptions and all(entry["robots_lost"] for entry in interruptions)
    robots_after = {row["robot"] for row in rows(out)[-4:]}
    assert "1" in robots_after  # robot 1 ran episodes again
    # One bag per robot; together they hold each episode once: those of the broken round (finished
    # or not) were taken back and recorded where they ran again.
    recorded = []
    for robot in ("robot0", "robot1"):
        with Reader(bag / robot) as reader:
            for connection, _, raw in reader.messages():
                if connection.topic == "/agent/episode":
                    message = TYPESTORE.deserialize_cdr(raw, connection.msgtype)
                    values = {kv.key: kv.value for kv in message.status[0].values}
                    recorded.append((int(values["episode"]), values["robot"], robot))
    assert sorted(e for e, _, _ in recorded) == list(range(16))
    assert all(f"/{folder}" == namespace for _, namespace, folder in recorded)
