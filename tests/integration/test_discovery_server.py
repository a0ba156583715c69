"""Two simulators and one agent that find each other through a Fast DDS discovery server on
loopback (launch_scripts/discovery_server.sh, the RMW wheel's ``fastdds discovery``), the set-up
README gives for several machines; and nothing is found once the server is gone.
"""

from __future__ import annotations

import csv
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.ros

ROOT = Path(__file__).resolve().parents[2]
SERVER = ROOT / "launch_scripts" / "discovery_server.sh"
LAUNCHER = ROOT / "launch_scripts" / "sar_launch.py"


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def train(out: Path, port: int, *extra: str) -> subprocess.CompletedProcess:
    # Without the session's XML profile (tests/conftest.py): a default participant profile would
    # replace the discovery settings that ROS_DISCOVERY_SERVER gives.
    env = {**{k: v for k, v in os.environ.items() if k != "FASTRTPS_DEFAULT_PROFILES_FILE"},
           "ROS_DISCOVERY_SERVER": f"127.0.0.1:{port}"}
    args = [sys.executable, str(LAUNCHER), "train", "--robots", "2", "--output-dir", str(out), "--max-restarts", "0",
            "-p", "preset:=strong", "-p", "episodes:=4", "-p", "episodes_per_part:=4", "-p", "max_steps:=20",
            "-p", "round_episodes:=2",
            "-p", "record:=off", *extra]
    return subprocess.run(args, env=env, capture_output=True, text=True, timeout=180)


def test_two_simulators_and_the_agent_meet_through_a_discovery_server(tmp_path: Path) -> None:
    port = free_udp_port()
    # Its own process group: the fastdds CLI runs the server binary as a child of its own.
    server = subprocess.Popen(["bash", str(SERVER), str(port), "127.0.0.1"], stdout=subprocess.PIPE,
                              stderr=subprocess.STDOUT, text=True, start_new_session=True)
    try:
        assert "Server is running" in server.stdout.readline() + server.stdout.readline()
        done = train(tmp_path / "run", port)
        assert done.returncode == 0, done.stderr[-4000:] + done.stdout[-4000:]
    finally:
        os.killpg(server.pid, signal.SIGTERM)
        server.wait(10)
    with (tmp_path / "run" / "episodes.csv").open() as handle:
        assert [row["robot"] for row in csv.DictReader(handle)] == ["0", "1", "0", "1"]
    # Without the server nobody finds anybody: the agent gives up (it would not without the server variable).
    started = time.monotonic()
    lonely = train(tmp_path / "alone", port, "-p", "service_timeout:=3.0", "-p", "reconnect_timeout:=2.0")
    assert lonely.returncode != 0 and time.monotonic() - started < 120
    assert "service sar_sim/set_parameters not available" in lonely.stderr + lonely.stdout
