"""Test-session set-up: DDS confined to this host and a ROS domain of the session's own.

This runs before any test module imports rclpy, so every in-process node and every node process
the tests start inherit these variables. The session runs in two pytest-xdist workers
(pytest.ini): every integration test in one of them, one after another (their graphs must not
overlap in time), the unit tests beside them; each worker has a domain of its own.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
# Concurrent sessions on one host must not hear each other: pick a domain from the pid (a worker
# is a process of its own), or from SAR_TEST_DOMAIN_ID plus the worker's number.
_WORKER = int(os.environ.get("PYTEST_XDIST_WORKER", "gw0").removeprefix("gw") or 0)
os.environ["ROS_DOMAIN_ID"] = (str(int(os.environ["SAR_TEST_DOMAIN_ID"]) + _WORKER)
                               if "SAR_TEST_DOMAIN_ID" in os.environ else str(100 + os.getpid() % 100))
os.environ.setdefault("PYTHONDONTWRITEBYTECODE", "1")
# A node killed without saying goodbye leaves the graph after 3 s, not Fast DDS's 20 s (the
# fault-injection tests kill nodes; see the profile). Transports and discovery range are untouched.
os.environ.setdefault("FASTRTPS_DEFAULT_PROFILES_FILE",
                      os.path.join(os.path.dirname(__file__), "dds", "short_lease.xml"))


INTEGRATION = Path(__file__).parent / "integration"


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """All integration tests in one xdist group: one worker runs them, in order."""
    for item in items:
        if INTEGRATION in Path(item.fspath).parents:
            item.add_marker(pytest.mark.xdist_group("integration"))
