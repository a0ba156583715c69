"""Loads a launch_scripts/ script or the launch file as a module, so tests can call its functions."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

REPO = Path(__file__).resolve().parents[1]
LAUNCH_SCRIPTS = REPO / "launch_scripts"
LAUNCH_FILE = REPO / "sar_agent" / "launch" / "train.launch.py"


def load_file(path: Path, name: str) -> ModuleType:
    spec = importlib.util.spec_from_file_location(name, path)
    assert spec is not None and spec.loader is not None, path
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


def load_script(name: str) -> ModuleType:
    """launch_scripts/<name>.py, imported under its file name: the scripts run by path. (The modules
    of launch_scripts.experiments run with -m and are imported as such.)"""
    return load_file(LAUNCH_SCRIPTS / f"{name}.py", name)


def load_launch_file() -> ModuleType:
    """sar_agent/launch/train.launch.py, as ros2 launch loads it: by path. Its graph is plain data, so
    this works without ``launch`` installed."""
    return load_file(LAUNCH_FILE, "train_launch")
