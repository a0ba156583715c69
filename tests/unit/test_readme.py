"""README: the SB3 example runs as printed, and the page stays a page."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

README = Path(__file__).resolve().parents[2] / "README.md"


def python_blocks() -> list[str]:
    return re.findall(r"```python\n(.*?)```", README.read_text(), re.DOTALL)


def test_the_sb3_example_runs_as_printed() -> None:
    (example,) = [block for block in python_blocks() if "stable_baselines3" in block]
    assert len(example.strip().splitlines()) <= 20
    # The same code with a budget a test affords: no learning starts, a few greedy steps.
    short = example.replace("total_timesteps=20_000", "total_timesteps=200").replace("range(400)", "range(20)")
    assert short != example
    done = subprocess.run([sys.executable, "-c", short], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    assert "successes in 400 greedy steps:" in done.stdout


def test_the_readme_is_for_users() -> None:
    lines = README.read_text().splitlines()
    assert len(lines) <= 250
    assert max(len(line) for line in lines) <= 120
    history = re.compile(r"\b(first|second|third|fourth|fifth|sixth|seventh|eighth|ninth|tenth|eleventh|twelfth|"
                         r"\d+(st|nd|rd|th)) session\b", re.IGNORECASE)
    assert not any(history.search(line) for line in lines)
