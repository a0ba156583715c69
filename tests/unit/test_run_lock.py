"""One process per mode of a run folder: a second one writing the same logs stops with a clear error."""

from __future__ import annotations

import signal
import subprocess
import sys
from pathlib import Path

import pytest
from procs import sources_env

from sar_agent.env_contract import RescueEnv
from sar_agent.trainer import RunConfig, RunFiles, RunFolderBusy, Runner

HOLDER = """
import sys, time
from pathlib import Path
from sar_agent.trainer import RunConfig, RunFiles
with RunFiles(RunConfig(mode="eval", eval_episodes=40, output_dir=Path(sys.argv[1]))).claimed():
    print("held", flush=True)
    time.sleep(120)
"""


class UnusedEnv(RescueEnv):
    """An env no episode may reach: the folder is refused first."""

    def reset(self, *, seed: int | None = None, options: dict | None = None):  # type: ignore[override]
        raise AssertionError("reset on a refused folder")

    def step_async(self, action: int) -> None:
        raise AssertionError("step on a refused folder")

    def step_wait(self):  # type: ignore[override]
        raise AssertionError("step on a refused folder")


def files(folder: Path, mode: str = "eval", shift: str = "") -> RunFiles:
    return RunFiles(RunConfig(mode=mode, eval_episodes=40, shift=shift, output_dir=folder))


def test_a_second_claim_of_the_same_mode_fails_clearly(tmp_path: Path) -> None:
    with files(tmp_path).claimed():
        with pytest.raises(RunFolderBusy, match=r"another process is running eval_40 in .*give this run another"):
            with files(tmp_path).claimed():
                pass
    with files(tmp_path).claimed():  # released at the end of the first
        pass


def test_other_modes_of_one_folder_run_side_by_side(tmp_path: Path) -> None:
    with files(tmp_path).claimed(), files(tmp_path, shift="dim_light").claimed(), \
            files(tmp_path, shift="grey_walls").claimed(), files(tmp_path, mode="train").claimed():
        held = sorted(p.name for p in tmp_path.glob(".*.lock"))
    assert held == [".episodes.lock", ".eval_40.lock", ".eval_40_dim_light.lock", ".eval_40_grey_walls.lock"]


def test_execute_refuses_a_busy_folder_before_touching_it(tmp_path: Path) -> None:
    run = RunConfig(mode="random", eval_episodes=2, max_steps=3, output_dir=tmp_path)
    with RunFiles(run).claimed():
        with pytest.raises(RunFolderBusy):
            Runner(env=UnusedEnv(), run=run, dqn=None, log=lambda _line: None).execute()  # type: ignore[arg-type]
    assert not (tmp_path / "random_2.csv").exists()


def test_a_killed_holder_leaves_no_stale_lock(tmp_path: Path) -> None:
    holder = subprocess.Popen([sys.executable, "-c", HOLDER, str(tmp_path)], env=sources_env(),
                              stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout is not None and holder.stdout.readline().strip() == "held"
        with pytest.raises(RunFolderBusy):
            with files(tmp_path).claimed():
                pass
        assert (tmp_path / ".eval_40.lock").read_text().strip() == str(holder.pid)
    finally:
        holder.send_signal(signal.SIGKILL)
        holder.wait(timeout=30)
    with files(tmp_path).claimed():  # the kernel dropped the dead process's lock
        pass
