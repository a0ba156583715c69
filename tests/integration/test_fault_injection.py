"""Faults cost time, never results, through the real processes: the simulator SIGKILLed twice and
the agent once under sar_launch (which starts both again), and a bag folder whose disk fills up.

The session's Fast DDS profile (tests/dds/short_lease.xml, from tests/conftest.py) lets a killed
node leave the graph after 3 s instead of 20 s; nothing else differs from a user's run.
"""

from __future__ import annotations

import contextlib
import csv
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest
import torch
import yaml
from procs import children

from sar_agent.checkpoint import load_checkpoint

pytestmark = pytest.mark.ros

ROOT = Path(__file__).resolve().parents[2]
LAUNCHER = ROOT / "launch_scripts" / "sar_launch.py"
RUN = ("-p", "episodes:=8", "-p", "episodes_per_part:=4", "-p", "max_steps:=30", "-p", "learning_starts:=20",
       "-p", "reconnect_timeout:=120.0", "-p", "observation_timeout:=2.0")
WALL_TIME_COLUMNS = {"steps_per_second", "wall_time"}
KILLS = {2: "sim_node", 4: "agent_node", 6: "sim_node"}  # after this many episodes, into the next one


def launch(out: Path, *params: str) -> subprocess.Popen:
    args = [sys.executable, str(LAUNCHER), "train", "--output-dir", str(out), "--respawn-delay", "1", *RUN, *params]
    log = (out.parent / f"{out.name}.log").open("w")
    return subprocess.Popen(args, stdout=log, stderr=subprocess.STDOUT, cwd=out.parent)


def episodes_done(out: Path) -> int:
    with contextlib.suppress(OSError):
        return max(0, len((out / "episodes.csv").read_text().splitlines()) - 1)
    return 0


def finish(process: subprocess.Popen, timeout: float) -> int:
    try:
        return process.wait(timeout)
    except subprocess.TimeoutExpired:
        process.send_signal(signal.SIGINT)
        process.wait(30)
        pytest.fail(f"the run did not finish within {timeout} s")


def comparable_rows(out: Path) -> list[dict[str, str]]:
    with (out / "episodes.csv").open() as handle:
        return [{k: v for k, v in row.items() if k not in WALL_TIME_COLUMNS} for row in csv.DictReader(handle)]


@contextlib.contextmanager
def small_disk(size: str = "200k"):  # noqa: ANN201
    """A tmpfs of ``size``, or None where mounting one is not possible (not root, no mount(8))."""
    folder = Path(tempfile.mkdtemp(prefix="sar_small_disk_"))
    mounted = os.geteuid() == 0 and shutil.which("mount") is not None and subprocess.run(
        ["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(folder)], capture_output=True).returncode == 0
    try:
        yield folder if mounted else None
    finally:
        if mounted:
            subprocess.run(["umount", str(folder)], check=False)
        folder.rmdir()


@pytest.fixture(scope="module")
def undisturbed(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path | None]:
    """The run without faults; recording everything into a 200 KiB disk where one can be mounted
    (recording never changes training, so this is the reference for both tests)."""
    out = tmp_path_factory.mktemp("undisturbed") / "run"
    out.mkdir()
    with small_disk() as disk:
        bag = disk / "bag" if disk is not None else out.parent / "bag"
        process = launch(out, "-p", "record:=all", "-p", f"bag_dir:={bag}")
        assert finish(process, 240) == 0, (out.parent / "run.log").read_text()[-6000:]
    return out, disk


def test_killed_simulator_twice_and_agent_once_change_nothing(undisturbed: tuple[Path, Path | None],
                                                              tmp_path: Path) -> None:
    clean, faulty = undisturbed[0], tmp_path / "faulty"
    faulty.mkdir()
    bag = tmp_path / "bag"
    process, killed = launch(faulty, "-p", "record:=all", "-p", f"bag_dir:={bag}"), []
    deadline = time.monotonic() + 400
    while process.poll() is None and time.monotonic() < deadline:
        due = [after for after in KILLS if after not in killed and episodes_done(faulty) >= after]
        if due:
            time.sleep(0.5)  # into the next episode
            pid = next(iter(children(process.pid, KILLS[due[0]])), None)
            if pid is not None:
                os.kill(pid, signal.SIGKILL)
                killed.append(due[0])
        time.sleep(0.1)
    log = (tmp_path / "faulty.log").read_text()
    assert finish(process, 5) == 0, log[-6000:]
    assert killed == sorted(KILLS), (killed, log[-6000:])
    assert log.count("sim_node exited with code -9") == 2 and log.count("agent_node exited with code -9") == 1

    assert comparable_rows(faulty) == comparable_rows(clean)
    weights = [load_checkpoint(run / "checkpoint.pt")["learner"]["online"] for run in (clean, faulty)]
    assert weights[0].keys() == weights[1].keys()
    assert all(torch.equal(weights[0][k], weights[1][k]) for k in weights[0])
    summaries = [json.loads((run / "episodes_summary.json").read_text()) for run in (clean, faulty)]
    assert summaries[0]["table1"] == summaries[1]["table1"]
    # What the faults cost is written down: the episodes the simulator broke off and ran again.
    assert not summaries[0]["faults"]["interruptions"]
    assert len(summaries[1]["faults"]["interruptions"]) >= 1
    # The bag holds each episode once, finished: the broken-off ones and the one the agent died in
    # were dropped, and every file on disk is listed and reads back in full.
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    listed = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]["relative_file_paths"]
    assert sorted(listed) == sorted(p.name for p in bag.glob("*.mcap")) and len(listed) == 8
    typestore, episodes = get_typestore(Stores.ROS2_JAZZY), []
    with Reader(bag) as reader:
        for connection, _, raw in reader.messages():
            message = typestore.deserialize_cdr(raw, connection.msgtype)
            if connection.topic == "/agent/episode":
                episodes.append({kv.key: kv.value for kv in message.status[0].values}["episode"])
    assert sorted(int(e) for e in episodes) == list(range(8))


def test_a_full_bag_disk_stops_recording_and_training_completes(undisturbed: tuple[Path, Path | None]) -> None:
    out, disk = undisturbed
    if disk is None:
        pytest.skip("mounting a small tmpfs needs root (tests/unit/test_recording_faults.py injects the OSError)")
    log = (out.parent / "run.log").read_text()
    assert len(comparable_rows(out)) == 8  # every episode trained
    stopped = json.loads((out / "episodes_summary.json").read_text())["faults"]["recording_stopped"]
    assert len(stopped) == 1 and stopped[0]["mode"] == "train" and 0 <= stopped[0]["episode"] < 8
    assert "no space left on the device" in stopped[0]["error"] and str(disk) in stopped[0]["error"]
    assert log.count("recording stopped from train episode") == 1, log[-6000:]  # one ERROR line, then quiet
