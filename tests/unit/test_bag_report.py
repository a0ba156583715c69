"""bag_report: the paper's tables from agent/episode records, figures, and exit codes."""

from __future__ import annotations

import os

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("ROS_DOMAIN_ID", str(100 + os.getpid() % 100))

import json  # noqa: E402
import shutil  # noqa: E402
from pathlib import Path  # noqa: E402

import matplotlib.image as mpimg  # noqa: E402
import pytest  # noqa: E402
from PIL import Image  # noqa: E402

from sar_agent.bag import report  # noqa: E402
from sar_agent.bag.reader import read_all  # noqa: E402
from sar_agent.bag.writer import BagWriter, RecordPolicy, WriterConfig  # noqa: E402
from sar_agent.tables import rate  # noqa: E402

import bagtools  # noqa: E402

PER_PART = 3
SPECS = bagtools.plan_run(n_train=7, n_eval=3, n_random=2, per_part=PER_PART, max_steps=24,
                          seed=11)


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> bagtools.WrittenRun:
    config = WriterConfig(chunk_size=16 * 1024, flush_interval_s=None, fsync=False)
    return bagtools.write_run(tmp_path_factory.mktemp("rep") / "run", SPECS,
                              RecordPolicy("light", frames_every=3), config)


@pytest.fixture(scope="module")
def result(run: bagtools.WrittenRun, tmp_path_factory: pytest.TempPathFactory) -> dict:
    code = report.main([str(run.folder), "--episodes-per-part", str(PER_PART)])
    assert code == 0
    return json.loads((run.folder / "report" / "summary.json").read_text())


def _expected_table1() -> list[dict]:
    rows = []
    train = [s for s in SPECS if s.mode == "train"]
    for part in sorted({s.episode // PER_PART for s in train}):
        eps = [s for s in train if s.episode // PER_PART == part]
        wins = [s.steps for s in eps if s.success]
        rows.append({"part": part + 1, "episodes": len(eps), "successes": len(wins),
                     "success_rate": len(wins) / len(eps), "minimum_steps": min(wins, default=None)})
    return rows


def _expected_table2() -> list[dict]:
    rows = []
    for mode in ("eval", "random"):
        eps = [s for s in SPECS if s.mode == mode]
        wins = [s.steps for s in eps if s.success]
        rows.append({"mode": mode, "episodes": len(eps), "successes": len(wins),
                     "success_rate": len(wins) / len(eps), "minimum_steps": min(wins, default=None),
                     "average_steps": sum(s.steps for s in eps) / len(eps)})
    return rows


def test_tables_equal_the_recorded_numbers(result: dict) -> None:
    got1 = [{k: r[k] for k in ("part", "episodes", "successes", "success_rate", "minimum_steps")}
            for r in result["table1"]]
    assert got1 == _expected_table1()
    got2 = [{k: r[k] for k in ("mode", "episodes", "successes", "success_rate", "minimum_steps",
                               "average_steps")} for r in result["table2"]]
    assert got2 == _expected_table2()
    assert result["max_steps"] == 24 and result["notes"] == []


def test_episode_rows(result: dict) -> None:
    rows = result["episodes"]
    assert [(r["mode"], r["episode"], r["steps"], r["success"]) for r in rows] == [
        (s.mode, s.episode, s.steps, s.success) for s in SPECS]
    assert all(r["odom_count"] == r["steps"] for r in rows)  # odom by time range
    framed = [(r["mode"], r["episode"]) for r in rows if r["image_count"]]
    assert framed == [(s.mode, s.episode) for s in SPECS
                      if s.mode != "train" or s.episode % 3 == 0]
    assert [r["finishing_step"] for r in rows] == [s.steps if s.success else 24 for s in SPECS]
    assert [r["epsilon"] for r in rows] == [s.epsilon for s in SPECS]


def test_outputs_exist_and_are_not_trivial(run: bagtools.WrittenRun, result: dict) -> None:
    out = run.folder / "report"
    for name in ("finishing_steps", "epsilon", "trajectories", "camera_strip", "paths"):
        path = out / f"{name}.png"
        assert result["figures"][name] == path.name
        image = mpimg.imread(path)
        assert path.stat().st_size > 5_000 and image.shape[0] > 100 and image.shape[1] > 200
        assert image.std() > 0.05  # drawn, not blank
    markdown = (out / "report.md").read_text()
    assert "| part |" in markdown and "| mode |" in markdown
    assert markdown.count("](") == 6 and "![" in markdown
    # The animation: one frame per recorded camera frame of the shortest successful evaluation episode.
    with Image.open(out / "episode.gif") as gif:
        episode = report.pick_animated_episode(report.collect(run.folder, report.ReadReport(str(run.folder))).episodes)
        assert gif.n_frames == episode.image_count and episode.success and episode.mode == "eval"


def test_stdout_tables(run: bagtools.WrittenRun, tmp_path: Path,
                       capsys: pytest.CaptureFixture[str]) -> None:
    assert report.main([str(run.folder), "--out", str(tmp_path / "o"),
                        "--episodes-per-part", str(PER_PART)]) == 0
    text = capsys.readouterr().out
    assert "Table 1" in text and "Table 2" in text
    for row in _expected_table1():
        assert rate(row["success_rate"]) in text
    random_row = _expected_table2()[1]
    assert f"{random_row['average_steps']:.2f}" in text
    assert (tmp_path / "o" / "summary.json").is_file()


def test_partial_bag_reports_what_it_read(run: bagtools.WrittenRun, tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    folder = tmp_path / "cut"
    shutil.copytree(run.folder, folder, ignore=shutil.ignore_patterns("report"))
    victim = folder / max(run.files, key=lambda p: p.stat().st_size).name  # many chunks
    whole = len(read_all(victim)[0])
    victim.write_bytes(victim.read_bytes()[: victim.stat().st_size // 2])
    kept, _ = read_all(victim)
    assert 0 < len(kept) < whole
    lost = 0 if any(m.topic == "/agent/episode" for m in kept) else 1
    assert report.main([str(folder), "--episodes-per-part", str(PER_PART)]) == 0
    out = capsys.readouterr().out
    assert "skipped:" in out and victim.name in out
    summary = json.loads((folder / "report" / "summary.json").read_text())
    assert lost == 1 and len(summary["episodes"]) == len(SPECS) - lost
    assert summary["read"]["files_partial"][0]["path"].endswith(victim.name)
    # The lost episode's messages are not merged into the next episode's time range.
    assert all(r["odom_count"] == r["steps"] for r in summary["episodes"])
    assert any("belong to no finished episode" in n for n in summary["notes"])
    # The cut file alone: no episode record survives, still a report and exit 0.
    assert report.main([str(victim), "--out", str(tmp_path / "alone")]) == 0
    assert "skipped:" in capsys.readouterr().out


def test_bad_paths_exit_non_zero(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert report.main([str(tmp_path / "missing")]) != 0
    (tmp_path / "dir").mkdir()
    assert report.main([str(tmp_path / "dir")]) != 0
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"GIF89a" + bytes(100))
    assert report.main([str(junk)]) != 0
    with BagWriter(WriterConfig(fsync=False)) as bag:
        bag.open(tmp_path / "empty")
        bagtools.add_topics(bag)
        bag.begin_file("nothing")
    assert report.main([str(tmp_path / "empty")]) != 0
    errors = capsys.readouterr().err.strip().splitlines()
    assert len(errors) == 4 and all(e.startswith("bag_report: error: ") for e in errors)
    assert "empty bag" in errors[-1] and "not an MCAP file" in errors[2]


def test_table2_has_one_row_per_shift_in_the_order_run(tmp_path: Path) -> None:
    """An evaluation with shift:=all records every shift into one bag: Table 2 splits it again."""
    specs = [bagtools.EpisodeSpec("eval", 0, k, steps=10 + k, success=k % 2 == 0, epsilon=0.0, arena_seed=k,
                                  shift=shift)
             for shift in ("", "dim_light", "latency") for k in range(4)]
    specs[5] = bagtools.EpisodeSpec("eval", 0, 1, steps=30, success=True, epsilon=0.0, arena_seed=1,
                                    shift="dim_light")
    run = bagtools.write_run(tmp_path / "shifts", specs)
    summary, lines = report.build(run.folder, tmp_path / "out", report.ReportConfig(episodes_per_part=4))
    rows = summary["table2"]
    assert [(r["mode"], r["shift"], r["episodes"], r["successes"]) for r in rows] == [
        ("eval", "", 4, 2), ("eval", "dim_light", 4, 3), ("eval", "latency", 4, 2)]
    assert rows[1]["average_steps"] == (10 + 30 + 12 + 13) / 4
    table = "\n".join(lines)
    assert "shift" in table and "nominal" in table and "dim_light" in table


def test_table2_has_one_row_per_layout_and_shift(tmp_path: Path) -> None:
    """An evaluation with layout:=all and a shift records every condition into one bag: Table 2 has a
    row for each, the paper's layout first; the figures' titles say the condition."""
    specs = [bagtools.EpisodeSpec("baseline", 0, k, steps=20 + k, success=k != 1, epsilon=0.0, arena_seed=k,
                                  layout=layout, shift=shift)
             for layout in ("paper", "swapped", "anywhere") for shift in ("", "grey_boxes") for k in range(3)]
    run = bagtools.write_run(tmp_path / "layouts", specs)
    summary, lines = report.build(run.folder, tmp_path / "out", report.ReportConfig(episodes_per_part=4))
    rows = summary["table2"]
    conditions = [(layout, shift) for layout in ("paper", "swapped", "anywhere") for shift in ("", "grey_boxes")]
    assert [(r["mode"], r["layout"], r["shift"], r["episodes"], r["successes"]) for r in rows] == [
        ("baseline", layout, shift, 3, 2) for layout, shift in conditions]
    table = "\n".join(lines)
    assert "layout" in table and "swapped" in table and "grey_boxes" in table
