"""The three packages build with colcon, and the built nodes run from where `ros2 run` looks for them.

`ros2 run PKG EXE` runs `<prefix>/lib/PKG/EXE`, where prefix is the first entry of
AMENT_PREFIX_PATH whose ament index holds PKG; `install/setup.bash` puts the build there. There is
no `ros2` CLI on this machine, so the test does that lookup itself (ament_index_python, as ros2cli
does) and starts what it finds, with setup.bash sourced.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.ros

REPO = Path(__file__).resolve().parents[2]
PACKAGES = ("sar_msgs_py", "sar_sim", "sar_agent")
BIN = Path(sys.executable).parent


def in_workspace(workspace: Path, script: str, timeout: float) -> subprocess.CompletedProcess:
    """``script`` in bash with the workspace's install/setup.bash sourced (and DDS on this host)."""
    env = {**os.environ, "PATH": f"{BIN}{os.pathsep}{os.environ['PATH']}", "PYTHONUNBUFFERED": "1"}
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    # Not `source ... && {script}`: with a `&` in the script that would background the whole list,
    # in a subshell whose pid is not the node's.
    return subprocess.run(["bash", "-c", f"source install/setup.bash || exit 1\n{script}"], cwd=workspace,
                          env=env, capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope="module")
def workspace(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("colcon")
    colcon = shutil.which("colcon", path=str(BIN))
    assert colcon, "colcon is in requirements.txt: run make install"
    done = subprocess.run([colcon, "build", "--base-paths", *(str(REPO / p) for p in PACKAGES),
                           "--build-base", "build", "--install-base", "install"],
                          cwd=root, capture_output=True, text=True, timeout=300,
                          env={**os.environ, "PATH": f"{BIN}{os.pathsep}{os.environ['PATH']}"})
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    for package in PACKAGES:
        assert f"Finished <<< {package}" in done.stdout, done.stdout[-2000:]
    return root


def test_the_ament_index_lists_the_packages_with_their_launch_and_config_files(workspace: Path) -> None:
    (workspace / "probe.py").write_text(
        "import sys\n"
        "from ament_index_python.packages import get_package_prefix, get_package_share_directory\n"
        "for package in sys.argv[1:]:\n"
        "    print(package, get_package_prefix(package), get_package_share_directory(package))\n")
    probe = in_workspace(workspace, f"{sys.executable} probe.py {' '.join(PACKAGES)}", 60)
    assert probe.returncode == 0, probe.stderr[-2000:]
    found = {line.split()[0]: line.split()[1:] for line in probe.stdout.splitlines()}
    for package in PACKAGES:
        prefix, share = map(Path, found[package])
        assert prefix == workspace / "install" / package, (package, prefix)  # this build, not the venv's
        assert (share / "package.xml").is_file()
    share = {p: Path(found[p][1]) for p in PACKAGES}
    assert (share["sar_agent"] / "launch" / "train.launch.py").is_file()
    assert (share["sar_agent"] / "config" / "agent.yaml").is_file()
    for policy in ("strong", "strong_nature", "deploy"):
        assert (share["sar_agent"] / "policies" / policy / "policy.pt").is_file(), policy
    assert (share["sar_sim"] / "config" / "sim.yaml").is_file()


def test_the_built_nodes_run_from_lib_pkg_as_ros2_run_starts_them(workspace: Path) -> None:
    """sim_node and agent_node from install/<pkg>/lib/<pkg>/: a random agent's two short episodes."""
    lib = workspace / "install"
    for package, executable in (("sar_sim", "sim_node"), ("sar_agent", "agent_node"), ("sar_agent", "bag_report")):
        assert os.access(lib / package / "lib" / package / executable, os.X_OK), executable
    script = (
        "install/sar_sim/lib/sar_sim/sim_node > sim.log 2>&1 & sim=$!; trap 'kill -TERM $sim 2>/dev/null' EXIT; "
        "install/sar_agent/lib/sar_agent/agent_node --ros-args -p mode:=random -p eval_episodes:=2 "
        "-p max_steps:=5 -p output_dir:=run -p bag_dir:=bag > agent.log 2>&1; code=$?; "
        "kill -TERM $sim; wait $sim; echo agent exit $code sim exit $?")  # a background job ignores SIGINT
    done = in_workspace(workspace, script, 180)
    agent_log = (workspace / "agent.log").read_text()
    assert "agent exit 0 sim exit 0" in done.stdout, done.stdout + done.stderr + agent_log[-3000:]
    # The built agent ran its own code: the modules come from the workspace's install, not the venv.
    assert "Table 2 (random): episodes 2" in agent_log
    where = in_workspace(workspace, f"{sys.executable} -c 'import sar_agent, sar_sim; "
                                    "print(sar_agent.__file__); print(sar_sim.__file__)'", 60)
    assert all(line.startswith(str(workspace / "install")) for line in where.stdout.split()), where.stdout
