"""Test-session set-up: DDS confined to this host and a ROS domain of the session's own.

This runs before any test module imports rclpy, so every in-process node and every node process
the tests start inherit these variables.
"""

from __future__ import annotations

import os

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
# Concurrent sessions on one host must not hear each other: pick a domain from the pid.
os.environ["ROS_DOMAIN_ID"] = os.environ.get("SAR_TEST_DOMAIN_ID", str(100 + os.getpid() % 100))
os.environ.setdefault("PYTHONDONTWRITEBYTECODE", "1")
