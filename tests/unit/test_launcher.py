"""launch_scripts/sar_launch.py's pure parts (its processes are tested in tests/integration)."""

from __future__ import annotations

import uuid

import pytest
import yaml

from scripts import load_script

ID_STARTS = ("7824796288e4", "123456789012", "abcdef012345")  # a double, an integer, a string to YAML


@pytest.mark.parametrize("hex_digits", [f"{start}{'0' * 20}" for start in ID_STARTS])
def test_a_launch_id_reaches_the_agent_as_a_string(hex_digits: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """ROS parameters given as -p NAME:=VALUE are typed by YAML's rules: a bare hex id can read as a
    double (7824796288e4) or an integer, and the agent's string parameter refuses it."""
    launcher = load_script("sar_launch")
    monkeypatch.setattr(uuid, "uuid4", lambda: uuid.UUID(hex=hex_digits))
    launch_id = launcher.new_launch_id()
    assert isinstance(yaml.safe_load(launch_id), str) and launch_id.endswith(hex_digits[:12])
    with pytest.raises(ValueError):
        float(launch_id)  # what rcl's parameter parser made of "7824796288e4"
    assert launcher.new_launch_id() == launch_id  # one uuid, one id


def launched(launcher: object, monkeypatch: pytest.MonkeyPatch, *argv: str) -> tuple[list[list[str]], list[str]]:
    """(each simulator's argv, the agent's argv) that ``sar_launch.py ARGV`` would start."""
    started: dict[str, object] = {}

    def supervise(agent: object, sims: list[object], _interrupted: object) -> int:
        started.update(agent=agent, sims=sims)
        return 0

    monkeypatch.setattr(launcher, "supervise", supervise)
    monkeypatch.setattr(launcher.signal, "signal", lambda *_args: None)
    assert launcher.main(list(argv)) == 0
    return [sim.argv for sim in started["sims"]], started["agent"].argv


def test_several_robots_wait_without_polling_unless_told_to(monkeypatch: pytest.MonkeyPatch) -> None:
    launcher = load_script("sar_launch")
    sims, agent = launched(launcher, monkeypatch, "train")
    assert not any("poll_period" in arg for arg in [*agent, *sims[0]])  # one robot: the nodes' own defaults
    sims, agent = launched(launcher, monkeypatch, "train", "--robots", "2")
    assert len(sims) == 2 and all("command_poll_period:=0.0" in sim for sim in sims)
    assert "observation_poll_period:=0.0" in agent and "robots:=/robot0,/robot1" in agent
    sims, agent = launched(launcher, monkeypatch, "train", "--robots", "2", "-s", "command_poll_period:=0.002",
                           "-p", "observation_poll_period:=0.01")
    assert all("command_poll_period:=0.002" in sim for sim in sims) and "observation_poll_period:=0.01" in agent
