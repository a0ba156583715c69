"""launch_scripts/results_table.py: the README's tables from run summaries (no ROS)."""

from __future__ import annotations

import json
from pathlib import Path

from scripts import load_script

results_table = load_script("results_table")


def write_eval(run: Path, stem: str, episodes: int, success_rate: float, average_steps: float) -> None:
    run.mkdir(exist_ok=True)
    table2 = {"episodes": episodes, "success_rate": success_rate, "average_steps": average_steps,
              "minimum_steps": 30}
    (run / f"{stem}_summary.json").write_text(json.dumps({"table2": table2}))


def test_a_run_is_its_configuration_and_seed(tmp_path: Path) -> None:
    for name in ("strong_seed3", "strong_gamma08_seed1", "strong", "strong_seedless"):
        (tmp_path / name).mkdir()
    runs = [results_table.Run.read(tmp_path / name) for name in ("strong_seed3", "strong_gamma08_seed1",
                                                                  "strong", "strong_seedless")]
    assert [(r.configuration, r.seed) for r in runs] == [("strong", 3), ("strong_gamma08", 1), ("strong", 0),
                                                         ("strong_seedless", 0)]


def test_the_headline_takes_the_default_seed_the_mean_and_the_pooled_100(tmp_path: Path) -> None:
    write_eval(tmp_path / "strong", "eval_40", 40, 0.8, 125.0)
    write_eval(tmp_path / "strong", "eval_100", 100, 0.81, 125.0)
    write_eval(tmp_path / "strong_seed1", "eval_40", 40, 0.675, 175.0)
    write_eval(tmp_path / "strong_seed1", "eval_100", 100, 0.79, 140.0)
    (tmp_path / "strong" / "train_wall_time.txt").write_text("training wall time: 960 s\n")
    runs = [results_table.Run.read(tmp_path / n) for n in ("strong_seed1", "strong")]
    lines = results_table.headline(runs)
    # mean of 80 and 67.5 is 73.75; 160 of 200 pooled, SE sqrt(.8 * .2 / 200)
    assert lines[3] == "| sar `strong` | 80 % | 125.00 | 73.8 % | 150.00 | 2 | 160/200 = 80 % (SE 2.8) | 16.0 min |"
    assert lines[2].startswith("| Abdeh et al. 2021 (Webots), one run | 56 % | 242.44 |")


def test_the_shift_table_means_each_condition_over_seeds(tmp_path: Path) -> None:
    for run, base in (("strong_dr", 0.9), ("strong_dr_seed1", 0.8)):
        write_eval(tmp_path / run, "eval_40", 40, base, 100.0)
        write_eval(tmp_path / run, "eval_40_dim_light", 40, base - 0.1, 120.0)
    write_eval(tmp_path / "strong_dr", "eval_40_hires", 40, 0.75, 130.0)  # one seed only: marked
    runs = [results_table.Run.read(tmp_path / n) for n in ("strong_dr", "strong_dr_seed1")]
    head, _, row = results_table.shift_table(runs, 40)
    assert head.strip("| ").split(" | ")[2:6] == ["nominal", "swapped", "anywhere", "grey_walls"]
    cells = row.strip("| ").split(" | ")
    assert cells[:6] == ["`strong_dr`", "2", "85 % / 100.00", "-", "-", "-"]  # nominal, then none of these
    assert cells[6] == "75 % / 120.00" and cells[-1] == "75 % / 130.00 (1)"


def test_the_suite_table_reads_the_test_split_and_the_baseline_s_folder(tmp_path: Path) -> None:
    write_eval(tmp_path / "baseline", "baseline_40_test", 40, 0.75, 150.0)
    write_eval(tmp_path / "baseline", "baseline_40_test_anywhere", 40, 0.8, 140.0)
    write_eval(tmp_path / "baseline", "baseline_40", 40, 0.5, 200.0)  # validation: not in the test table
    (row,) = results_table.shift_table([results_table.Run.read(tmp_path / "baseline")], 40, "test")[2:]
    assert row.strip("| ").split(" | ")[:5] == ["`baseline`", "1", "75 % / 150.00", "-", "80 % / 140.00"]


def test_rates_show_the_decimal_they_take(tmp_path: Path) -> None:
    write_eval(tmp_path / "paper", "eval_40", 40, 17 / 40, 257.625)
    lines = results_table.run_rows([results_table.Run.read(tmp_path / "paper")])
    assert lines[2] == "| `paper` | eval_40 | 40 | 42.5 % | 257.62 | 30 |"


def test_a_peer_s_evaluations_get_a_row_beside_the_configuration(tmp_path: Path) -> None:
    write_eval(tmp_path / "strong", "eval_40", 40, 0.8, 125.0)
    write_eval(tmp_path / "strong", "peer_sb3_dqn_eval_40", 40, 0.775, 172.4)
    write_eval(tmp_path / "strong", "peer_sb3_dqn_eval_100", 100, 0.82, 150.0)
    write_eval(tmp_path / "strong_seed1", "eval_40", 40, 0.7, 160.0)
    write_eval(tmp_path / "strong_seed1", "peer_sb3_dqn_eval_40", 40, 0.725, 180.0)
    lines = results_table.headline([results_table.Run.read(tmp_path / n) for n in ("strong", "strong_seed1")])
    assert lines[4] == ("| peer `sb3_dqn` at `strong`'s env steps | 77.5 % | 172.40 | 75 % | 176.20 | 2 | "
                        "82/100 = 82 % (SE 3.8) | - |")
