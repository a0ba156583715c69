"""Reader: whole bags, crashed recorders (SIGKILL), cut files, and clear errors."""

from __future__ import annotations

import os

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("ROS_DOMAIN_ID", str(100 + os.getpid() % 100))

import json  # noqa: E402
import shutil  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

import pytest  # noqa: E402

from sar_agent.bag.common import BagError  # noqa: E402
from sar_agent.bag.reader import ReadReport, bag_topics, read_all, read_messages  # noqa: E402
from sar_agent.bag.writer import BagWriter, RecordPolicy, WriterConfig  # noqa: E402
from sar_msgs_py import names  # noqa: E402

import bagtools  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
SMALL_CHUNKS = WriterConfig(chunk_size=16 * 1024, flush_interval_s=None, fsync=False)

# A recorder that writes three whole episodes, then dies (SIGKILL) inside the fourth.
RECORDER = r"""
import json, sys, time
from pathlib import Path
import bagtools as bt
from sar_agent.bag.writer import BagWriter, RecordPolicy, WriterConfig

folder = Path(sys.argv[1])
specs = bt.plan_run(n_train=4, n_eval=0, n_random=0, max_steps=20)
bag = BagWriter(WriterConfig(chunk_size=8 * 1024, flush_interval_s=None, fsync=False))
bag.open(folder)
bt.add_topics(bag)
rec = bt.EpisodeWriter(bag, RecordPolicy("all"))
for spec in specs[:3]:
    bag.begin_file(f"train {spec.episode}")
    rec.episode(spec)
    bag.end_file()
finished = dict(rec.counts)
bag.begin_file("train 3")
victim = rec.start(specs[3])
for k in range(8):
    rec.step(specs[3], k, victim)
bag.flush()  # from here on, what was written is in complete chunks on disk
durable = sum(rec.counts.values()) - sum(finished.values())
bag.write("cmd_vel", b"\x00\x01\x00\x00" + bytes(48), rec.now)  # stays in the open chunk
print(json.dumps({"finished": finished, "durable": durable}), flush=True)
time.sleep(60)
"""


def _env() -> dict[str, str]:
    env = dict(os.environ)
    paths = [ROOT / "sar_agent", ROOT / "sar_msgs_py", ROOT / "tests"]
    env["PYTHONPATH"] = os.pathsep.join(str(p) for p in paths)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    return env


def _counts(messages: list) -> dict[str, int]:
    out: dict[str, int] = {}
    for m in messages:
        out[m.topic] = out.get(m.topic, 0) + 1
    return out


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> bagtools.WrittenRun:
    return bagtools.write_run(tmp_path_factory.mktemp("r") / "run", config=SMALL_CHUNKS)


def test_reads_a_whole_bag_and_decodes(run: bagtools.WrittenRun) -> None:
    messages, report = read_all(run.folder)
    assert _counts(messages) == run.counts
    assert not report.partial and report.skipped_line() == ""
    assert report.messages_recovered == sum(run.counts.values())
    assert len(report.files) == len(run.files)
    first = next(m for m in messages if m.topic == "/agent/episode")
    values = {kv.key: kv.value for kv in first.decode().status[0].values}
    spec = run.episodes[0]
    assert values["steps"] == str(spec.steps) and values["mode"] == spec.mode
    image = next(m for m in messages if m.topic == "/image_raw").decode()
    assert (image.width, image.height, image.encoding) == (52, 39, "rgb8")
    assert bag_topics(run.folder)["/odom"].message_count == run.counts["/odom"]


def test_single_file_topic_and_time_filters(run: bagtools.WrittenRun) -> None:
    one, _ = read_all(run.files[1])
    assert {m.file for m in one} == {run.files[1].name}
    odom, _ = read_all(run.folder, topics=[names.TOPIC_ODOM])
    assert {m.topic for m in odom} == {"/odom"} and len(odom) == run.counts["/odom"]
    start, end = odom[10].log_time_ns, odom[40].log_time_ns
    window, report = read_all(run.folder, topics=["odom"], start_ns=start, end_ns=end)
    assert [m.log_time_ns for m in window] == [m.log_time_ns for m in odom[10:40]]
    assert not report.partial
    # A window holding nothing is an empty selection, not an "empty bag" error.
    assert read_all(run.folder, start_ns=2**62)[0] == []
    assert read_all(run.files[0], topics=["odom"], start_ns=2**62)[0] == []


def test_light_policy_keeps_frames_of_some_episodes(tmp_path: Path) -> None:
    specs = bagtools.plan_run(n_train=4, n_eval=1, n_random=0, max_steps=6)
    run = bagtools.write_run(tmp_path / "light", specs, RecordPolicy("light", frames_every=2))
    framed = {m.file for m in read_all(run.folder, topics=["image_raw"])[0]}
    names_by_episode = [f.name for f in run.files]
    assert framed == {names_by_episode[i] for i in (0, 2, 4)}  # train 0, train 2, eval 0
    assert run.counts["/odom"] == sum(s.steps for s in specs)


def test_sigkill_mid_episode(tmp_path: Path) -> None:
    folder = tmp_path / "crash"
    proc = subprocess.Popen([sys.executable, "-c", RECORDER, str(folder)], env=_env(),
                            stdout=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline() if proc.stdout else ""
    finally:
        proc.kill()  # SIGKILL: no finally blocks, no atexit, no flush in the recorder
        proc.wait(timeout=10)
    expected = json.loads(line)
    files = sorted(folder.glob("*.mcap"))
    assert [f.name for f in files] == [f"crash_{i}.mcap" for i in range(4)]
    report = ReadReport(str(folder))
    messages = list(read_messages(folder, report=report))
    listed = [m for m in messages if m.file != "crash_3.mcap"]
    assert _counts(listed) == expected["finished"]  # earlier episodes: complete
    partial = report.files_partial
    assert [Path(f.path).name for f in partial] == ["crash_3.mcap"]
    assert not partial[0].listed and partial[0].label == "train 3"
    assert partial[0].messages == expected["durable"] > 0  # up to the last complete chunk
    assert "no footer" in partial[0].reason and "crash_3.mcap" in report.skipped_line()
    assert "/odom" in bag_topics(folder)


def test_file_cut_at_half_is_partial(run: bagtools.WrittenRun, tmp_path: Path) -> None:
    folder = tmp_path / "run"
    shutil.copytree(run.folder, folder)
    victim = folder / run.files[2].name
    whole = len(read_all(victim)[0])
    data = victim.read_bytes()
    victim.write_bytes(data[: len(data) // 2])
    messages, report = read_all(folder)
    partial = report.files_partial
    assert [Path(f.path).name for f in partial] == [victim.name]
    assert 0 < partial[0].messages < whole
    assert len(messages) == sum(run.counts.values()) - whole + partial[0].messages
    assert "truncated" in report.skipped_line()


def test_corrupt_chunk_is_skipped_not_fatal(run: bagtools.WrittenRun, tmp_path: Path) -> None:
    path = tmp_path / "flip.mcap"
    data = bytearray(run.files[0].read_bytes())
    data[len(data) // 3] ^= 0xFF  # inside a compressed chunk
    path.write_bytes(bytes(data))
    messages, report = read_all(path)
    assert report.partial and report.files_partial[0].skipped_chunks >= 1
    assert 0 < len(messages) < len(read_all(run.files[0])[0])


def test_clear_errors(tmp_path: Path) -> None:
    with pytest.raises(BagError, match="no such bag"):
        list(read_messages(tmp_path / "missing"))
    (tmp_path / "empty_dir").mkdir()
    with pytest.raises(BagError, match="not a bag"):
        list(read_messages(tmp_path / "empty_dir"))
    text = tmp_path / "notes.mcap"
    text.write_text("these are not the bytes you are looking for")
    with pytest.raises(BagError, match="not an MCAP file"):
        list(read_messages(text))
    with BagWriter(WriterConfig(fsync=False)) as bag:
        bag.open(tmp_path / "nothing")
        bagtools.add_topics(bag)
        bag.begin_file("empty")
    with pytest.raises(BagError, match="empty bag"):
        list(read_messages(tmp_path / "nothing"))
    (tmp_path / "nothing" / "metadata.yaml").write_text(": : not yaml [")
    with pytest.raises(BagError, match="metadata"):
        list(read_messages(tmp_path / "nothing"))
