"""The benchmark scripts run end to end and print their figures (tiny sizes; no timing is asserted)."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
FIGURE = r"(\d+\.\d+)"


def run_benchmark(script: str, *args: str) -> str:
    done = subprocess.run([sys.executable, str(REPO / "benchmarks" / script), *args], env=dict(os.environ),
                          capture_output=True, text=True, timeout=240, cwd=REPO)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-4000:]
    return done.stdout


def test_bench_sim_steps_a_real_sim_node_through_ros_env() -> None:
    text = run_benchmark("bench_sim.py", "--steps", "30", "--rounds", "2")
    assert len(re.findall(r"^round \d: core", text, re.MULTILINE)) == 2
    core = float(re.search(rf"core world steps/s \(physics \+ render, defaults\):\s+{FIGURE}", text).group(1))
    ros = float(re.search(rf"ROS lockstep steps/s \(separate client process\):\s+{FIGURE}", text).group(1))
    ratio = float(re.search(rf"ratio ROS / core \(median of 2 rounds\):\s+{FIGURE}", text).group(1))
    assert core > 0 and ros > 0 and ratio > 0


def test_bench_sim_ab_interleaves_two_checkouts_and_sums_them_up() -> None:
    text = run_benchmark("bench_sim_ab.py", str(REPO), str(REPO), "--runs", "1", "--", "--steps", "20",
                         "--rounds", "1")
    assert [line.split(":")[0] for line in text.splitlines() if line.startswith("run ")] == ["run 1 A", "run 1 B"]
    for label in ("A", "B"):
        assert re.search(rf"^{label}: ratio ROS / core {FIGURE} .* per step: core {FIGURE} ms, ROS {FIGURE} ms",
                         text, re.MULTILINE), text


def test_bench_graph_times_the_guards_with_and_without_the_cache() -> None:
    text = run_benchmark("bench_graph.py", "--calls", "50", "--rounds", "2")
    for name in ("sim_node per command, graph query", "sim_node per command, cached", "agent per step, graph query",
                 "agent per step, cached"):
        assert float(re.search(rf"{name} \((?:before|now)\)\s+{FIGURE} us", text).group(1)) > 0, name


def test_bench_camera_prints_the_adapter_cost_and_render_ratios() -> None:
    text = run_benchmark("bench_camera.py", "--frames", "20", "--steps", "20", "--rounds", "2",
                         "--hires-steps", "2")
    rgb8 = re.search(rf"640x480 rgb8\s+{FIGURE}\s+{FIGURE}\s+{FIGURE}\s+{FIGURE}\s+{FIGURE}x\s+target <= 1 ms", text)
    assert all(float(figure) > 0 for figure in rgb8.groups())  # new wall, CPU, old wall, CPU, old / new
    for encoding in ("bgra8", "mono8", "yuv422_yuy2", r"jpeg \(compressed\)"):
        assert re.search(rf"640x480 {encoding}\s+{FIGURE}", text), encoding
    assert len(re.findall(r"^round \d: native", text, re.MULTILINE)) == 2
    assert float(re.search(rf"render 160x120\s+{FIGURE} steps/s\s+ratio {FIGURE}", text).group(2)) > 0
    assert re.search(rf"randomization 'train'\s+{FIGURE} steps/s", text)


def test_bench_soak_samples_both_nodes_of_a_training_run(tmp_path: Path) -> None:
    out = tmp_path / "soak"
    text = run_benchmark("bench_soak.py", "--preset", "paper", "--episodes", "3", "--max-steps", "60",
                         "--interval", "1", "--output-dir", str(out))
    for node in ("sim_node", "agent_node"):
        assert re.search(rf"ep +-?\d+  {node} +pid +\d+  RSS +{FIGURE} MB  fds +\d+", text), node
        assert re.search(rf"^{node} +\d+ +{FIGURE} MB +{FIGURE} MB +[+-]{FIGURE} MB", text, re.MULTILINE), node
    rows = (out / "soak.csv").read_text().splitlines()
    assert rows[0] == "elapsed_s,episodes,node,pid,rss_mb,fds" and len(rows) > 4


def test_bench_robots_prints_steps_per_second_and_scaling_for_one_and_two_robots() -> None:
    text = run_benchmark("bench_robots.py", "--robots", "1", "2", "--episodes", "4", "--max-steps", "15",
                         "--modes", "random", "--rounds", "2")
    for round_number in (1, 2):
        assert re.search(rf"round {round_number} random N=1: +{FIGURE} env steps/s", text), text
        assert re.search(rf"round {round_number} random N=2: +{FIGURE} env steps/s .* {FIGURE}x N=1, "
                         rf"efficiency {FIGURE}", text), text
    # Medians over the rounds, and each configuration's ratio to the first, taken round by round.
    assert re.search(rf"random N=1 +{FIGURE} env steps/s +ratio +1\.00x", text), text
    assert re.search(rf"random N=2 +{FIGURE} env steps/s +ratio +{FIGURE}x +\(rounds: {FIGURE}, {FIGURE}\)",
                     text), text


def test_peers_trains_sb3_dqn_on_the_run_s_budget_and_writes_summaries_beside_it(tmp_path: Path) -> None:
    run = tmp_path / "strong"
    run.mkdir()
    (run / "episodes.csv").write_text("mode,part,episode,steps\ntrain,0,0,120\ntrain,0,1,80\n")
    # Training seed 1, evaluated (as paper_protocol.sh evaluates every seed) on the arenas of seed 1 000 000.
    (run / "episodes_summary.json").write_text(json.dumps({"arena_seed": 1}))
    (run / "eval_40_summary.json").write_text(json.dumps({"arena_seed": 1_000_000}))
    text = run_benchmark("peers.py", str(run), "--eval", "2", "--learning-starts", "50")
    assert "peer sb3_dqn: 200 env steps (the run took 200), seed 1" in text
    assert re.search(r"greedy on 2 held-out arenas: success \d+ %, average steps \d+\.\d\d", text), text
    summary = json.loads((run / "peer_sb3_dqn_eval_2_summary.json").read_text())
    assert summary["env_steps"] == 200 and summary["table2"]["episodes"] == 2 and summary["arena_seed"] == 1_000_000
    assert (run / "peer_sb3_dqn.zip").is_file() and len((run / "peer_sb3_dqn_eval_2.csv").read_text().splitlines()) == 3


def test_bench_learner_prints_a_row_per_configuration_with_its_ratio() -> None:
    text = run_benchmark("bench_learner.py", "strong", "strong_recurrent", "--rounds", "1", "--updates", "2",
                         "--actions", "3")
    rows = [line for line in text.splitlines() if line.startswith("| `")]
    assert [row.split("|")[1].strip() for row in rows] == ["`strong`", "`strong_recurrent`"]
    assert rows[0].split("|")[5].strip() == "1.00"  # the reference
    assert rows[1].split("|")[3].strip() == "32"  # 4 sequences of 8 steps: strong's 32 TD terms
    assert all(len(row.split("|")) == 10 and float(row.split("|")[8]) > 0 for row in rows)  # the two robots' pass


def test_bench_live_view_prints_steps_per_second_and_the_on_off_ratio() -> None:
    text = run_benchmark("bench_live_view.py", "--episodes", "1", "--max-steps", "20", "--rounds", "1")
    for mode in ("off", "on", "on_stalled"):
        assert re.search(rf"training steps/s, live view {mode} *: +{FIGURE} +in its hooks +{FIGURE} us/step +"
                         rf"SDK threads +{FIGURE} us/step", text), mode
    assert re.search(r"the viewer received \(last 'on' run\): [1-9]\d* messages", text), text
    assert float(re.search(rf"ratio live view on / off:\s+{FIGURE}", text).group(1)) > 0


def test_bench_learner_process_prints_both_rates_and_their_ratio() -> None:
    text = run_benchmark("bench_learner_process.py", "--episodes", "1", "--max-steps", "250", "--rounds", "1")
    assert re.search(r"round 1: thread +\d+\.\d env steps/s, learner process +\d+\.\d \(\d+\.\d\dx\)", text), text
    assert re.search(r"median: the learner process at \d+\.\d\dx", text), text
