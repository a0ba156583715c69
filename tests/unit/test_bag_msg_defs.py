"""msg_defs: ros2msg schema text and RIHS01 hashes from the installed interface files."""

from __future__ import annotations

import os

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("ROS_DOMAIN_ID", str(100 + os.getpid() % 100))

import numpy as np  # noqa: E402
import pytest  # noqa: E402
from mcap.records import Schema  # noqa: E402
from mcap_ros2.decoder import DecoderFactory  # noqa: E402
from rclpy.serialization import serialize_message  # noqa: E402
from rosbags.typesys import Stores, get_types_from_msg, get_typestore  # noqa: E402

from sar_agent.bag import msg_defs  # noqa: E402
from sar_msgs_py import names  # noqa: E402

import bagtools  # noqa: E402

RECORDED_TYPES = sorted(set(names.TYPE_NAMES.values()))


def _samples() -> dict[str, object]:
    rng = np.random.default_rng(1)
    spec = bagtools.EpisodeSpec("train", 0, 3, 10, True, 0.5, 1)
    return {
        "sensor_msgs/msg/Image": bagtools.image(2, 5, rng),
        "nav_msgs/msg/Odometry": bagtools.odometry(0.25, -0.5, 0.3, 7),
        "geometry_msgs/msg/Twist": bagtools.twist(1),
        "geometry_msgs/msg/PoseStamped": bagtools.victim_pose(0.5, 0.5, 9),
        "visualization_msgs/msg/MarkerArray": bagtools.arena(3, 11)[0],
        "diagnostic_msgs/msg/DiagnosticArray": bagtools.step_record(spec, 4, 2, (1, 2, 3), 0.4, 1),
    }


def test_layout_matches_rosbag2_for_odometry() -> None:
    text = msg_defs.message_definition("nav_msgs/msg/Odometry")
    root = msg_defs.interface_file("nav_msgs/msg/Odometry", ".msg").read_text("utf-8")
    assert text.startswith(root)
    sep = "\n" + "=" * 80 + "\nMSG: "
    headers = [chunk.split("\n", 1)[0] for chunk in text.split(sep)[1:]]
    # Depth first, each package's dependency set sorted, no repeats, names as written.
    assert headers == [
        "geometry_msgs/PoseWithCovariance", "geometry_msgs/Pose", "geometry_msgs/Point",
        "geometry_msgs/Quaternion", "geometry_msgs/TwistWithCovariance", "geometry_msgs/Twist",
        "geometry_msgs/Vector3", "std_msgs/Header", "builtin_interfaces/Time",
    ]


@pytest.mark.parametrize("type_name", sorted(_samples()))
def test_definition_decodes_real_cdr(type_name: str) -> None:
    msg = _samples()[type_name]
    data = serialize_message(msg)
    text = msg_defs.message_definition(type_name)
    # mcap_ros2 (what Foxglove-style readers use) ...
    schema = Schema(id=1, name=type_name, encoding="ros2msg", data=text.encode())
    decoded = DecoderFactory().decoder_for("cdr", schema)(data)
    # ... and rosbags, parsing the same text into a fresh type store.
    store = get_typestore(Stores.EMPTY)
    store.register(get_types_from_msg(text, type_name))
    other = store.deserialize_cdr(data, type_name)
    if type_name == "nav_msgs/msg/Odometry":
        assert decoded.pose.pose.position.x == other.pose.pose.position.x == 0.25
        assert decoded.child_frame_id == names.FRAME_BASE
    if type_name == "sensor_msgs/msg/Image":
        assert bytes(decoded.data) == bytes(other.data) == bytes(msg.data)
    if type_name == "visualization_msgs/msg/MarkerArray":
        assert len(decoded.markers) == len(other.markers) == 25
        assert decoded.markers[-1].ns == "victim"
    if type_name == "diagnostic_msgs/msg/DiagnosticArray":
        keys = [kv.key for kv in decoded.status[0].values]
        assert keys == [kv.key for kv in other.status[0].values] == list(names.STEP_KEYS)


@pytest.mark.parametrize("type_name", RECORDED_TYPES)
def test_type_hash_matches_independent_computation(type_name: str) -> None:
    digest = msg_defs.type_hash(type_name)
    assert digest is not None and digest.startswith("RIHS01_") and len(digest) == 7 + 64
    assert digest == get_typestore(Stores.ROS2_JAZZY).hash_rihs01(type_name)


def test_unknown_types() -> None:
    with pytest.raises(msg_defs.DefinitionNotFoundError):
        msg_defs.message_definition("no_such_pkg/msg/Nope")
    assert msg_defs.type_hash("no_such_pkg/msg/Nope") is None
    with pytest.raises(ValueError):
        msg_defs.split_type_name("not a type")
