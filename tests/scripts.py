"""Loads a launch_scripts/ script as a module, so unit tests can call its functions."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

LAUNCH_SCRIPTS = Path(__file__).resolve().parents[1] / "launch_scripts"


def load_script(name: str) -> ModuleType:
    """launch_scripts/<name>.py (``experiments/eval_noise`` for one beside the experiments), imported
    under its file name (the scripts are not a package)."""
    spec = importlib.util.spec_from_file_location(Path(name).name, LAUNCH_SCRIPTS / f"{name}.py")
    assert spec is not None and spec.loader is not None, name
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up there
    spec.loader.exec_module(module)
    return module
