"""Processes of the tests: the environment a child imports the sources with, and a run's processes
from /proc (Linux): children of a launcher by command line, alive or not."""

from __future__ import annotations

import contextlib
import os
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def sources_env(**extra: str) -> dict[str, str]:
    """This environment (the session's ROS domain and all) with the repository's sources first on
    PYTHONPATH, so that a child process imports the code pytest does (pytest.ini's pythonpath)."""
    sources = [str(REPO / p) for p in ("sar_msgs_py", "sar_sim", "sar_agent", "tests")]
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(sources + [env["PYTHONPATH"]] if env.get("PYTHONPATH") else sources)
    env.update(extra)
    return env


def children(parent: int, *needles: str) -> list[int]:
    """Pids of ``parent``'s children whose command line has every one of ``needles`` (as a part's
    end, like a program name, or anywhere in one part), oldest first."""
    found = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        with contextlib.suppress(OSError, ValueError, IndexError):
            fields = stat.read_text().rsplit(")", 1)[1].split()
            parts = [part.decode(errors="replace") for part in (stat.parent / "cmdline").read_bytes().split(b"\0")]
            if int(fields[1]) == parent and all(any(needle in part for part in parts) for needle in needles):
                found.append((int(fields[19]), int(stat.parent.name)))  # start time, pid
    return [pid for _, pid in sorted(found)]


def alive(pid: int) -> bool:
    """Running, not a zombie waiting for its parent."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except (OSError, IndexError):
        return False
