"""Robot profiles and RosEnvConfig: complete data, the conventions they pick, the camera check (no graph)."""

from __future__ import annotations

import math

import pytest
from sensor_msgs.msg import CameraInfo

from sar_agent.profiles import PROFILE_KEYS, ROBOT_PROFILES, profile
from sar_agent.ros_env import EXACT, LATEST, TWIST, TWIST_STAMPED, WHEELS, RosEnvConfig, check_camera, recorded_topics


def config_for(name: str, **extra: object) -> RosEnvConfig:
    values = {**profile(name), **extra}
    values["mode"] = values.pop("control_mode")
    return RosEnvConfig(**values)


def test_every_profile_sets_every_key_and_nothing_else() -> None:
    assert set(ROBOT_PROFILES) == {"sar_sim", "epuck2", "webots_epuck"}
    for name, values in ROBOT_PROFILES.items():
        assert tuple(values) == PROFILE_KEYS, name
        config_for(name)  # each is a valid RosEnvConfig
    with pytest.raises(TypeError):
        ROBOT_PROFILES["epuck2"]["command_type"] = "wheels"  # read-only
    with pytest.raises(ValueError, match="unknown robot_profile 'turtlebot'"):
        profile("turtlebot")


def test_sar_sim_profile_is_the_env_default() -> None:
    assert config_for("sar_sim") == RosEnvConfig()


def test_profiles_pick_their_robots_conventions() -> None:
    epuck2, webots = config_for("epuck2"), config_for("webots_epuck")
    assert (epuck2.mode, epuck2.reset_mode, epuck2.resolved_command_type, epuck2.resolved_sync) == \
        ("realtime", "manual", TWIST, LATEST)
    assert epuck2.wheel_separation == 0.05685  # epuck_ros2's wheel_distance
    assert (webots.image_topic, webots.command_topic, webots.resolved_command_type) == \
        ("/camera/image_color", "/cmd_vel", TWIST_STAMPED)
    assert webots.wheel_separation == pytest.approx(0.05694)  # 0.052 x diff_drive's multiplier 1.095
    assert RosEnvConfig().resolved_sync == EXACT


def test_command_type_follows_a_wheel_velocities_topic_unless_set() -> None:
    assert RosEnvConfig(command_topic="wheel_velocities").resolved_command_type == WHEELS
    assert RosEnvConfig(command_topic="/robot1/wheel_velocities").resolved_command_type == WHEELS
    assert RosEnvConfig(command_topic="wheel_velocities", command_type="twist").resolved_command_type == TWIST


@pytest.mark.parametrize("field, value, message", [
    ("command_type", "joystick", "command_type must be one of"), ("image_transport", "theora", "image_transport"),
    ("sync", "approximate", "sync must be one of"), ("image_topic", "", "image_topic must not be empty"),
    ("wheel_separation", 0.0, "wheel_separation"),
])
def test_a_bad_env_config_is_refused(field: str, value: object, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        RosEnvConfig(**{field: value})


def test_the_recorder_gets_each_topic_under_its_robots_name_and_type() -> None:
    topics = recorded_topics(config_for("webots_epuck"))
    assert topics["image_raw"][:2] == ("/camera/image_color", "sensor_msgs/msg/Image")
    assert topics["cmd_vel"][:2] == ("/cmd_vel", "geometry_msgs/msg/TwistStamped")
    compressed = recorded_topics(config_for("epuck2", image_transport="compressed"))
    assert compressed["image_raw"][:2] == ("image_raw/compressed", "sensor_msgs/msg/CompressedImage")


def _info(width: int, height: int, fx: float) -> CameraInfo:
    return CameraInfo(width=width, height=height, k=[fx, 0.0, width / 2, 0.0, fx, height / 2, 0.0, 0.0, 1.0])


def test_the_camera_check_reports_field_of_view_and_aspect() -> None:
    trained = RosEnvConfig()
    same = check_camera(_info(640, 480, 320 / math.tan(0.42)), trained)
    assert same is not None and same.warnings() == []
    epuck2 = check_camera(_info(640, 480, 940.8), trained)
    assert epuck2.horizontal_fov == pytest.approx(2 * math.atan(320 / 940.8))  # 0.6557 rad
    (line,) = epuck2.warnings()
    assert "field of view is 0.656 rad" in line and "0.840 rad" in line
    # A 16:9 webcam with the trained field of view over its central 4:3 part: only the aspect is reported.
    wide = check_camera(_info(1280, 720, 480 / math.tan(0.42)), trained)
    assert wide.cropped_fov == pytest.approx(0.84, abs=2e-3)
    (line,) = wide.warnings()
    assert "aspect 1.778" in line and "cropped centrally to 1.333" in line
    assert check_camera(CameraInfo(width=640, height=480), trained) is None  # no intrinsics: nothing to check


def test_shift_lists_name_one_evaluation_each() -> None:
    from sar_agent.agent_node import shift_list
    from sar_sim.randomization import SHIFTS

    assert shift_list("") == [""] and shift_list("hires") == ["hires"]
    assert shift_list("all") == ["", *SHIFTS]
    assert shift_list("nominal, grey_walls,latency") == ["", "grey_walls", "latency"]
    for bad in ("fog", "hires,hires", "nominal,,latency"):
        with pytest.raises(ValueError, match="shift must be"):
            shift_list(bad)


def test_layout_lists_name_one_evaluation_each() -> None:
    from sar_agent.agent_node import layout_list

    assert layout_list("") == [""] and layout_list("paper") == [""] and layout_list("swapped") == ["swapped"]
    assert layout_list("all") == ["", "swapped", "anywhere"]
    assert layout_list("anywhere, paper") == ["anywhere", ""]
    for bad in ("middle", "swapped,swapped", "paper,"):
        with pytest.raises(ValueError, match="layout must be"):
            layout_list(bad)
