"""BagWriter: rosbag2-compatible folders, checked with independent readers (rosbags, mcap)."""

from __future__ import annotations

import os

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("ROS_DOMAIN_ID", str(100 + os.getpid() % 100))

from pathlib import Path  # noqa: E402

import pytest  # noqa: E402
import yaml  # noqa: E402
from mcap.reader import make_reader  # noqa: E402
from rclpy.serialization import serialize_message  # noqa: E402
from rosbags.rosbag2 import Reader  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

from sar_agent.bag import msg_defs  # noqa: E402
from sar_agent.bag.common import BagError  # noqa: E402
from sar_agent.bag.writer import (  # noqa: E402
    BagWriter,
    QosSpec,
    RecordPolicy,
    WriterConfig,
    parse_qos_profiles,
    qos_profiles_yaml,
)
from sar_msgs_py import names  # noqa: E402

import bagtools  # noqa: E402

QOS_FIELDS = ["history", "depth", "reliability", "durability", "deadline", "lifespan",
              "liveliness", "liveliness_lease_duration", "avoid_ros_namespace_conventions"]


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> bagtools.WrittenRun:
    return bagtools.write_run(tmp_path_factory.mktemp("w") / "run")


def test_rosbags_reads_every_message_of_every_topic(run: bagtools.WrittenRun) -> None:
    store = get_typestore(Stores.ROS2_JAZZY)
    counts: dict[str, int] = {}
    with Reader(run.folder) as reader:
        assert {c.topic for c in reader.connections} == set(run.counts)
        for connection, _, raw in reader.messages():
            msg = store.deserialize_cdr(raw, connection.msgtype)
            counts[connection.topic] = counts.get(connection.topic, 0) + 1
            if connection.topic == "/agent/episode":
                assert msg.status[0].name == names.EPISODE_STATUS_NAME
        qos = {c.topic: c.ext.offered_qos_profiles[0] for c in reader.connections}
        digests = {c.topic: c.digest for c in reader.connections}
    assert counts == run.counts
    assert qos["/image_raw"].reliability.name == "BEST_EFFORT" and qos["/image_raw"].depth == 5
    assert qos["/arena_markers"].durability.name == "TRANSIENT_LOCAL"
    assert digests["/odom"] == msg_defs.type_hash("nav_msgs/msg/Odometry")


def test_mcap_records_carry_rosbag2_fields(run: bagtools.WrittenRun) -> None:
    with open(run.files[0], "rb") as handle:
        reader = make_reader(handle)
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        assert summary is not None
        for channel in summary.channels.values():
            schema = summary.schemas[channel.schema_id]
            assert channel.message_encoding == "cdr"
            assert schema.encoding == "ros2msg"
            assert schema.data.decode() == msg_defs.message_definition(schema.name)
            assert channel.metadata["topic_type_hash"] == msg_defs.type_hash(schema.name)
            profiles = yaml.safe_load(channel.metadata["offered_qos_profiles"])
            assert list(profiles[0]) == QOS_FIELDS
            assert profiles[0]["history"] == "keep_last"  # words, as metadata version 9
        labels = [m.metadata["label"] for m in reader.iter_metadata() if m.name == "sar_bag"]
    assert labels == ["train 0"]


def test_metadata_yaml_is_version_9(run: bagtools.WrittenRun) -> None:
    info = yaml.safe_load((run.folder / "metadata.yaml").read_text())
    info = info["rosbag2_bagfile_information"]
    assert info["version"] == 9 and info["storage_identifier"] == "mcap"
    assert info["ros_distro"] == "jazzy"
    assert info["compression_format"] == "" and info["compression_mode"] == ""
    assert info["relative_file_paths"] == [p.name for p in run.files]
    assert [f["path"] for f in info["files"]] == [p.name for p in run.files]
    assert info["message_count"] == sum(run.counts.values())
    assert sum(f["message_count"] for f in info["files"]) == info["message_count"]
    first, last = info["files"][0], info["files"][-1]
    start = first["starting_time"]["nanoseconds_since_epoch"]
    end = last["starting_time"]["nanoseconds_since_epoch"] + last["duration"]["nanoseconds"]
    assert info["starting_time"]["nanoseconds_since_epoch"] == start
    assert info["duration"]["nanoseconds"] == end - start
    topics = {t["topic_metadata"]["name"]: t for t in info["topics_with_message_count"]}
    assert {n: t["message_count"] for n, t in topics.items()} == run.counts
    odom = topics["/odom"]["topic_metadata"]
    assert odom["type"] == "nav_msgs/msg/Odometry" and odom["serialization_format"] == "cdr"
    assert odom["type_description_hash"] == msg_defs.type_hash("nav_msgs/msg/Odometry")
    assert list(odom["offered_qos_profiles"][0]) == QOS_FIELDS
    assert "train 0" in info["custom_data"]["sar.file_labels"]


def test_qos_round_trip() -> None:
    specs = [QosSpec(), QosSpec.sensor_data(), QosSpec.latched(), QosSpec("keep_all", 0)]
    text = qos_profiles_yaml(specs)
    assert parse_qos_profiles(text) == specs
    assert parse_qos_profiles([s.to_dict() for s in specs]) == specs
    old = [{"history": 1, "depth": 3, "reliability": 2, "durability": 1}]  # metadata v8 ints
    assert parse_qos_profiles(old) == [QosSpec("keep_last", 3, "best_effort", "transient_local")]
    with pytest.raises(ValueError):
        QosSpec(reliability="sometimes")  # type: ignore[arg-type]


def test_record_policy() -> None:
    light = RecordPolicy()
    assert light.mode == "light" and light.frames_every == 25
    assert light.records("odom", 3, False) and light.records("/cmd_vel", 3, False)
    assert not light.records("image_raw", 3, False)
    assert light.records("image_raw", 0, False) and light.records("/image_raw", 50, False)
    assert light.records("image_raw", 3, True)
    assert RecordPolicy("all").records("image_raw", 3, False)
    only = RecordPolicy("eval_only")
    assert only.records("image_raw", 3, True) and not only.records("odom", 0, False)
    assert not RecordPolicy("off").records("agent/episode", 0, True)
    with pytest.raises(ValueError):
        RecordPolicy("most")  # type: ignore[arg-type]


def test_default_policy_fits_the_400_episode_budget(tmp_path: Path) -> None:
    """Measure bytes per step (with and without frames) and project the paper-sized run."""
    steps = 150
    specs = [bagtools.EpisodeSpec("train", 0, 1, steps, True, 0.5, 1),  # no frames (light)
             bagtools.EpisodeSpec("train", 0, 25, steps, True, 0.5, 2)]  # frames
    run = bagtools.write_run(tmp_path / "size", specs, RecordPolicy())
    plain, framed = (f.stat().st_size / steps for f in run.files)
    total_steps, per_episode, eval_episodes = 150_000, 375, 20
    framed_steps = (400 // 25) * per_episode + eval_episodes * per_episode
    projected = (total_steps - framed_steps) * plain + framed_steps * framed
    assert plain < 1_000 and framed < 5_500
    assert projected < 300e6, f"{projected / 1e6:.0f} MB"


def test_errors_and_append(tmp_path: Path) -> None:
    folder = tmp_path / "bag"
    odom = serialize_message(bagtools.odometry(0, 0, 0, 1))
    bag = BagWriter(WriterConfig(fsync=False))
    with pytest.raises(BagError):
        bag.begin_file()  # not open
    bag.open(folder)
    bag.add_topic(names.TOPIC_ODOM, "nav_msgs/msg/Odometry")
    with pytest.raises(BagError):
        bag.add_topic(names.TOPIC_ODOM, "geometry_msgs/msg/Twist")
    with pytest.raises(BagError):
        bag.write("odom", odom, 1)  # no file open
    bag.begin_file("a")
    with pytest.raises(BagError):
        bag.write("cmd_vel", odom, 1)  # undeclared topic
    bag.write("odom", odom, 10)
    bag.close()  # closes the open file too
    with pytest.raises(BagError):
        BagWriter().open(folder)  # exists, not empty
    with BagWriter(WriterConfig(fsync=False)) as again:
        again.open(folder, append=True)
        again.add_topic(names.TOPIC_CMD_VEL, "geometry_msgs/msg/Twist")
        again.begin_file("b")
        again.write("/odom", odom, 20)
        again.write("cmd_vel", serialize_message(bagtools.twist(0)), 21)
    info = yaml.safe_load((folder / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["relative_file_paths"] == ["bag_0.mcap", "bag_1.mcap"]
    counts = {t["topic_metadata"]["name"]: t["message_count"]
              for t in info["topics_with_message_count"]}
    assert counts == {"/odom": 2, "/cmd_vel": 1}
    assert info["duration"]["nanoseconds"] == 11
    with Reader(folder) as reader:
        assert sum(1 for _ in reader.messages()) == 3


def test_a_finished_file_taken_back_is_unlisted_deleted_and_uncounted(tmp_path: Path) -> None:
    folder = tmp_path / "bag"
    odom = serialize_message(bagtools.odometry(0, 0, 0, 1))
    with BagWriter(WriterConfig(fsync=False)) as bag:
        bag.open(folder)
        bag.add_topic(names.TOPIC_ODOM, "nav_msgs/msg/Odometry")
        for label, stamps in (("train 3", (1, 2)), ("train 4", (3,))):
            bag.begin_file(label)
            for stamp in stamps:
                bag.write("odom", odom, stamp)
            bag.end_file()
        assert bag.remove_file("train 3") and not bag.remove_file("train 9")
        bag.begin_file("train 3")  # the episode recorded again
        bag.write("odom", odom, 5)
    info = yaml.safe_load((folder / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["relative_file_paths"] == ["bag_1.mcap", "bag_2.mcap"]
    assert sorted(p.name for p in folder.glob("*.mcap")) == ["bag_1.mcap", "bag_2.mcap"]
    assert info["topics_with_message_count"][0]["message_count"] == 2 == info["message_count"]
    with Reader(folder) as reader:
        assert [timestamp for _, timestamp, _ in reader.messages()] == [3, 5]


def test_trailing_files_recorded_again_are_taken_back_up_to_the_first_kept(tmp_path: Path) -> None:
    odom = serialize_message(bagtools.odometry(0, 0, 0, 1))
    with BagWriter(WriterConfig(fsync=False)) as bag:
        bag.open(tmp_path / "bag")
        bag.add_topic(names.TOPIC_ODOM, "nav_msgs/msg/Odometry")
        for stamp, label in enumerate(("train 5", "validate 0", "train 6", "train 7"), start=1):
            bag.begin_file(label)
            bag.write("odom", odom, stamp)
            bag.end_file()
        again = {"train 5", "train 6", "train 7"}
        assert bag.remove_trailing(lambda label: label in again) == ["train 7", "train 6"]
        assert bag.remove_trailing(lambda label: label in again) == []  # "validate 0" stops it
    info = yaml.safe_load((tmp_path / "bag" / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["relative_file_paths"] == ["bag_0.mcap", "bag_1.mcap"]
    assert sorted(p.name for p in (tmp_path / "bag").glob("*.mcap")) == ["bag_0.mcap", "bag_1.mcap"]
