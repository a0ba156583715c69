"""The three ament_python packages as installed into the venv by ``make install`` (non-editable).

The sim_node parameters vs. the default YAML are compared against a running node in
tests/integration/test_sim_node.py (test_default_yaml_matches_declared_parameters).
"""

from __future__ import annotations

import configparser
import json
import os
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
import yaml

REPO = Path(__file__).resolve().parents[2]
PREFIX = Path(sys.prefix)
PACKAGES = ("sar_msgs_py", "sar_sim", "sar_agent")
CONSOLE_SCRIPTS = ("sim_node", "agent_node", "bag_report", "bag_play")


def _installed_python(code: str) -> str:
    """Run ``code`` in a fresh interpreter that sees only the installed packages, with the ament index
    of the venv prefix; returns its stdout."""
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "AMENT_PREFIX_PATH")}
    env["AMENT_PREFIX_PATH"] = str(PREFIX)
    result = subprocess.run([sys.executable, "-c", code], env=env, cwd="/", capture_output=True, text=True,
                            timeout=60)
    assert result.returncode == 0, result.stderr
    return result.stdout


@pytest.fixture(scope="module")
def index_lookup() -> dict[str, dict[str, str]]:
    code = (
        "import importlib, json\n"
        "from ament_index_python.packages import get_package_share_directory, get_package_prefix\n"
        f"packages = {PACKAGES!r}\n"
        "print(json.dumps({p: {'share': get_package_share_directory(p), 'prefix': get_package_prefix(p),\n"
        "                      'module': importlib.import_module(p).__file__} for p in packages}))\n"
    )
    return json.loads(_installed_python(code).strip().splitlines()[-1])


@pytest.mark.parametrize("package", PACKAGES)
def test_ament_index_finds_the_package_in_the_venv(index_lookup: dict, package: str) -> None:
    found = index_lookup[package]
    assert Path(found["prefix"]) == PREFIX
    assert Path(found["share"]) == PREFIX / "share" / package
    assert (PREFIX / "share" / "ament_index" / "resource_index" / "packages" / package).is_file()
    assert (PREFIX / "share" / package / "package.xml").is_file()
    # A real install: the module imported outside the repository lives in site-packages.
    module = Path(found["module"])
    assert PREFIX in module.parents and REPO / package not in module.parents, module


@pytest.mark.parametrize("package", PACKAGES)
def test_every_installed_module_has_its_source(index_lookup: dict, package: str) -> None:
    """No module the source no longer has: a stale copy left in the package's build/ would be
    installed again and shadow the change that removed it."""
    installed = Path(index_lookup[package]["module"]).parent
    stale = [str(module.relative_to(installed)) for module in installed.rglob("*.py")
             if not (REPO / package / package / module.relative_to(installed)).is_file()]
    assert not stale, f"installed but not in {package}/{package}/: {stale}"


def test_sim_share_files_are_installed() -> None:
    share = PREFIX / "share" / "sar_sim"
    for installed, source in ((share / "config" / "sim.yaml", REPO / "sar_sim" / "config" / "sim.yaml"),
                              (share / "urdf" / "epuck.urdf", REPO / "sar_sim" / "sar_sim" / "data" / "epuck.urdf")):
        assert installed.is_file(), installed
        assert installed.read_bytes() == source.read_bytes(), f"{installed} is stale: run make install"
    params = yaml.safe_load((share / "config" / "sim.yaml").read_text())
    assert set(params) == {"sar_sim"} and "ros__parameters" in params["sar_sim"]
    ET.parse(share / "urdf" / "epuck.urdf")  # well-formed


def test_agent_share_files_are_installed() -> None:
    share = PREFIX / "share" / "sar_agent"
    for relative in ("launch/train.launch.py", "config/agent.yaml"):
        installed, source = share / relative, REPO / "sar_agent" / relative
        assert installed.is_file(), installed
        assert installed.read_bytes() == source.read_bytes(), f"{installed} is stale: run make install"


def test_experiments_are_package_data_found_from_any_working_directory() -> None:
    """``-p experiment:=NAME`` from / (as ros2 run starts a node): the registry comes with the module."""
    code = ("import json; from sar_agent.presets import EXPERIMENTS_DIR, config_named; "
            "print(json.dumps([str(EXPERIMENTS_DIR), sorted(p.name for p in EXPERIMENTS_DIR.glob('*.yaml')), "
            "config_named('strong_nostall').stall_penalty]))")
    where, installed, stall_penalty = json.loads(_installed_python(code).strip().splitlines()[-1])
    assert PREFIX in Path(where).parents, where
    source = REPO / "sar_agent" / "sar_agent" / "experiments"
    assert installed == sorted(p.name for p in source.glob("*.yaml")), "stale experiments: run make install"
    assert all((Path(where) / name).read_bytes() == (source / name).read_bytes() for name in installed)
    assert stall_penalty == 0.0


def test_urdf_is_installed_as_package_data() -> None:
    code = "from sar_sim.world import urdf_path; p = urdf_path(); print(p, p.is_file())"
    path, exists = _installed_python(code).split()
    assert exists == "True" and PREFIX in Path(path).parents


@pytest.mark.parametrize("package", PACKAGES)
def test_package_xml(package: str) -> None:
    root = ET.parse(REPO / package / "package.xml").getroot()
    assert root.tag == "package" and root.get("format") == "3"
    assert root.findtext("name") == package
    assert root.findtext("export/build_type") == "ament_python"
    for tag in ("version", "description", "maintainer", "license"):
        assert (root.findtext(tag) or "").strip(), f"{package}/package.xml lacks <{tag}>"


@pytest.mark.parametrize("package", PACKAGES)
def test_setup_cfg_puts_scripts_where_ros2_run_looks(package: str) -> None:
    parser = configparser.ConfigParser()
    assert parser.read(REPO / package / "setup.cfg")
    assert parser.get("develop", "script_dir") == f"$base/lib/{package}"
    assert parser.get("install", "install_scripts") == f"$base/lib/{package}"
    # setuptools wants underscores: dashed keys are deprecated and ignored by newer versions.
    for section in parser.sections():
        assert all("-" not in key for key in parser[section]), dict(parser[section])


@pytest.mark.parametrize("package", PACKAGES)
def test_resource_marker_exists(package: str) -> None:
    assert (REPO / package / "resource" / package).is_file()


@pytest.mark.parametrize("script", CONSOLE_SCRIPTS)
def test_console_scripts_exist_in_the_venv(script: str) -> None:
    path = Path(sys.executable).parent / script
    assert path.is_file() and os.access(path, os.X_OK), path
