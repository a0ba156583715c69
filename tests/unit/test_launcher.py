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
