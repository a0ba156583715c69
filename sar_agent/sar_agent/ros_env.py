"""``RosEnv``: the rescue task over the simulator's (or a real e-puck's) ROS 2 topics.

Where the agent and its users import it from. Its parts live in ``sar_agent.ros``: ``config``
(``RosEnvConfig``, ``recorded_topics``), ``pairing`` (image, odometry and victim pose by stamp;
pure), ``intake`` (the observation topics), ``commands`` (the command publisher), ``simulator``
(its services, or a manual reset), ``graph`` (one sar graph per domain), ``camera`` and ``env``.
"""

from __future__ import annotations

from sar_agent.ros.camera import CameraCheck, check_camera
from sar_agent.ros.config import (
    COMMAND_TYPES,
    COMPRESSED,
    MANUAL_RESET_MODE,
    RAW,
    SERVICE_RESET_MODE,
    TWIST,
    TWIST_STAMPED,
    WHEELS,
    MessageTap,
    RosEnvConfig,
    recorded_topics,
)
from sar_agent.ros.env import RosEnv
from sar_agent.ros.graph import GraphConflict
from sar_agent.ros.pairing import CLOCK_JUMP_BACK_SEC, EXACT, LATEST
from sar_agent.ros.shutdown import publish
from sar_agent.ros.simulator import SERVICE_RETRY_SEC

__all__ = [
    "CLOCK_JUMP_BACK_SEC", "COMMAND_TYPES", "COMPRESSED", "EXACT", "LATEST", "MANUAL_RESET_MODE", "RAW",
    "SERVICE_RESET_MODE", "SERVICE_RETRY_SEC", "TWIST", "TWIST_STAMPED", "WHEELS", "CameraCheck", "GraphConflict",
    "MessageTap", "RosEnv", "RosEnvConfig", "check_camera", "publish", "recorded_topics",
]
