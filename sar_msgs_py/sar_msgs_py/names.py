"""Topic, service and frame names of the sar node graph: the one place that spells them.

All topic names are relative, so a namespace (``ros2 run ... --ros-args -r __ns:=/robot1``)
holds one robot, exactly like the real e-puck2 driver (cyberbotics/epuck_ros2).
"""

from __future__ import annotations

# Simulator (or real robot driver) outputs.
TOPIC_IMAGE = "image_raw"  # sensor_msgs/msg/Image, rgb8
TOPIC_CAMERA_INFO = "camera_info"  # sensor_msgs/msg/CameraInfo
TOPIC_ODOM = "odom"  # nav_msgs/msg/Odometry, ground truth (motion-capture stand-in)
TOPIC_VICTIM_POSE = "victim_pose"  # geometry_msgs/msg/PoseStamped, ground truth
TOPIC_ARENA_MARKERS = "arena_markers"  # visualization_msgs/msg/MarkerArray, latched per arena
TOPIC_CLOCK = "/clock"  # rosgraph_msgs/msg/Clock (absolute: there is one clock per graph)

# Simulator (or real robot driver) inputs.
TOPIC_CMD_VEL = "cmd_vel"  # geometry_msgs/msg/Twist
TOPIC_WHEEL_VELOCITIES = "wheel_velocities"  # std_msgs/msg/Float64MultiArray [left, right] rad/s

# Services.
SERVICE_RESET = "reset"  # std_srvs/srv/Trigger
# The agent's own (node-private): with reset_mode manual, "the robot is in place, start the episode".
SERVICE_EPISODE_READY = "~/episode_ready"  # std_srvs/srv/Trigger

# Agent outputs (live state for plots and recorders).
TOPIC_AGENT_STEP = "agent/step"  # diagnostic_msgs/msg/DiagnosticArray, one per control step
TOPIC_AGENT_EPISODE = "agent/episode"  # diagnostic_msgs/msg/DiagnosticArray, one per episode
TOPIC_AGENT_STATUS = "agent/status"  # diagnostic_msgs/msg/DiagnosticArray, 1 Hz counters

# How the world is stepped: lockstep (each command advances exactly one control period, then one
# observation comes back) or realtime (the world runs on its own clock, as a real robot does).
LOCKSTEP, REALTIME = "lockstep", "realtime"

# Node names.
SIM_NODE_NAME = "sar_sim"
AGENT_NODE_NAME = "sar_agent"

# Frames (REP 105): odom is world-fixed, base_link rides on the robot.
FRAME_ODOM = "odom"
FRAME_BASE = "base_link"
FRAME_CAMERA_OPTICAL = "camera_optical_frame"  # REP 103 optical: z forward, x right, y down

# Message type names as rosbag2 writes them.
TYPE_NAMES: dict[str, str] = {
    TOPIC_IMAGE: "sensor_msgs/msg/Image",
    TOPIC_CAMERA_INFO: "sensor_msgs/msg/CameraInfo",
    TOPIC_ODOM: "nav_msgs/msg/Odometry",
    TOPIC_VICTIM_POSE: "geometry_msgs/msg/PoseStamped",
    TOPIC_ARENA_MARKERS: "visualization_msgs/msg/MarkerArray",
    TOPIC_CLOCK: "rosgraph_msgs/msg/Clock",
    TOPIC_CMD_VEL: "geometry_msgs/msg/Twist",
    TOPIC_WHEEL_VELOCITIES: "std_msgs/msg/Float64MultiArray",
    TOPIC_AGENT_STEP: "diagnostic_msgs/msg/DiagnosticArray",
    TOPIC_AGENT_EPISODE: "diagnostic_msgs/msg/DiagnosticArray",
}

# Keys of the agent's DiagnosticArray records (status[0].values, KeyValue strings).
STEP_STATUS_NAME = "sar_agent/step"
STEP_KEYS = ("mode", "episode", "step", "action", "reward", "epsilon", "q_values", "distance", "robot")
EPISODE_STATUS_NAME = "sar_agent/episode"
EPISODE_KEYS = (
    "mode", "part", "episode", "steps", "success", "return", "epsilon", "loss",
    "arena_seed", "arena_index", "steps_per_second", "wall_time", "shift", "robot", "layout",
)
STATUS_NAME = "sar_agent/status"
