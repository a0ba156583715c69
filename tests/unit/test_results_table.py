"""launch_scripts/results_table.py: the per-seed summary of configurations (no ROS)."""

from __future__ import annotations

import json
from pathlib import Path

from scripts import load_script

results_table = load_script("results_table")


def write_eval(run: Path, episodes: int, success_rate: float, average_steps: float) -> None:
    run.mkdir(exist_ok=True)
    table2 = {"episodes": episodes, "success_rate": success_rate, "average_steps": average_steps,
              "minimum_steps": 30}
    (run / f"eval_{episodes}_summary.json").write_text(json.dumps({"table2": table2}))


def test_configuration_strips_only_a_seed_suffix() -> None:
    assert results_table.configuration(Path("runs/strong_seed3")) == "strong"
    assert results_table.configuration(Path("runs/strong_gamma08_seed1")) == "strong_gamma08"
    assert results_table.configuration(Path("runs/strong")) == "strong"
    assert results_table.configuration(Path("runs/strong_seedless")) == "strong_seedless"


def test_seed_table_means_over_seeds_and_pools_the_100_arena_episodes(tmp_path: Path) -> None:
    write_eval(tmp_path / "strong", 40, 0.8, 125.0)
    write_eval(tmp_path / "strong", 100, 0.81, 125.0)
    write_eval(tmp_path / "strong_seed1", 40, 0.675, 175.0)
    write_eval(tmp_path / "strong_seed1", 100, 0.79, 140.0)
    write_eval(tmp_path / "paper", 40, 0.6, 225.0)  # one seed only: no row
    lines = results_table.seed_table([tmp_path / "strong", tmp_path / "strong_seed1", tmp_path / "paper"])
    assert len(lines) == 3
    # mean of 80 and 67.5 is 73.75; 160 of 200 pooled, SE sqrt(.8 * .2 / 200)
    assert lines[2] == "| `strong` | 2 | 80 / 67.5 % | 73.8 % | 150.0 | 160/200 = 80 % (SE 2.8, 2 seeds) |"


def test_no_seed_table_without_repeated_configurations(tmp_path: Path) -> None:
    write_eval(tmp_path / "strong", 40, 0.8, 125.0)
    assert results_table.seed_table([tmp_path / "strong"]) == []


def test_a_row_shows_a_rate_to_the_decimal_it_takes() -> None:
    table2 = {"episodes": 40, "success_rate": 17 / 40, "average_steps": 257.625, "minimum_steps": 30}
    assert results_table.row("r", table2, "1 min") == ("r", "42.5%", "257.62", "30", "1 min")
    assert results_table.row("r", {**table2, "success_rate": 0.6}, "")[1] == "60%"
    assert results_table.row("r", {**table2, "minimum_steps": None}, "")[3] == "-"  # no success
