"""The QoS a topic was offered with, as rosbag2 stores it (pure Python, no rclpy).

rosbag2 keeps each topic's offered QoS profiles twice: as the ``offered_qos_profiles`` channel
metadata string of every MCAP file (a YAML list) and as a list in metadata.yaml. Both forms are
written and parsed here; older bags (metadata version <= 8) store rmw enum numbers for the words.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import yaml

from .common import BagError, dump_yaml

# RMW_DURATION_INFINITE as rosbag2 Jazzy writes it for "no deadline/lifespan/lease".
INFINITE_DURATION: dict[str, int] = {"sec": 9223372036, "nsec": 854775807}

History = Literal["keep_last", "keep_all"]
Reliability = Literal["reliable", "best_effort"]
Durability = Literal["volatile", "transient_local"]

# rmw enum values, for metadata version <= 8 files that store numbers instead of words.
_HISTORY_INTS = {1: "keep_last", 2: "keep_all"}
_RELIABILITY_INTS = {1: "reliable", 2: "best_effort"}
_DURABILITY_INTS = {1: "transient_local", 2: "volatile"}


@dataclass(frozen=True)
class QosSpec:
    """The QoS a topic was offered with (the parts that matter for playback)."""

    history: History = "keep_last"
    depth: int = 10
    reliability: Reliability = "reliable"
    durability: Durability = "volatile"

    def __post_init__(self) -> None:
        if self.history not in ("keep_last", "keep_all"):
            raise ValueError(f"bad history {self.history!r}")
        if self.reliability not in ("reliable", "best_effort"):
            raise ValueError(f"bad reliability {self.reliability!r}")
        if self.durability not in ("volatile", "transient_local"):
            raise ValueError(f"bad durability {self.durability!r}")
        if self.depth < 0:
            raise ValueError(f"bad depth {self.depth}")

    @classmethod
    def sensor_data(cls) -> QosSpec:
        """rclpy's qos_profile_sensor_data: keep-last 5, best effort, volatile."""
        return cls(depth=5, reliability="best_effort")

    @classmethod
    def latched(cls, depth: int = 1) -> QosSpec:
        """Reliable transient-local, for once-per-episode topics such as arena_markers."""
        return cls(depth=depth, durability="transient_local")

    def to_dict(self) -> dict[str, Any]:
        """The rosbag2 metadata version 9 form (words, every field, rosbag2's key order)."""
        return {
            "history": self.history,
            "depth": self.depth,
            "reliability": self.reliability,
            "durability": self.durability,
            "deadline": dict(INFINITE_DURATION),
            "lifespan": dict(INFINITE_DURATION),
            "liveliness": "automatic",
            "liveliness_lease_duration": dict(INFINITE_DURATION),
            "avoid_ros_namespace_conventions": False,
        }

    @classmethod
    def from_dict(cls, item: Mapping[str, Any]) -> QosSpec:
        """Parse one recorded profile (words or rmw numbers; unknown values -> defaults)."""
        history = _word(item.get("history"), _HISTORY_INTS, "keep_last")
        reliability = _word(item.get("reliability"), _RELIABILITY_INTS, "reliable")
        durability = _word(item.get("durability"), _DURABILITY_INTS, "volatile")
        depth = int(item.get("depth") or 0)
        if history == "keep_last" and depth <= 0:
            depth = 10  # recorded "unknown/0" history: fall back to rclpy's usual depth
        return cls(history, depth, reliability, durability)  # type: ignore[arg-type]


def _word(value: Any, numbers: Mapping[int, str], default: str) -> str:
    if isinstance(value, int) and not isinstance(value, bool):
        return numbers.get(value, default)
    if isinstance(value, str) and value in numbers.values():
        return value
    return default


def qos_profiles_yaml(profiles: Sequence[QosSpec]) -> str:
    """The ``offered_qos_profiles`` channel-metadata string (a YAML list, as yaml-cpp dumps)."""
    return dump_yaml([p.to_dict() for p in profiles]).rstrip("\n")


def parse_qos_profiles(value: str | Sequence[Mapping[str, Any]] | None) -> list[QosSpec]:
    """Inverse of :func:`qos_profiles_yaml`; also takes the list form of metadata.yaml v9."""
    if not value:
        return []
    items = yaml.safe_load(value) if isinstance(value, str) else value
    if not isinstance(items, list):
        raise BagError(f"offered_qos_profiles is not a list: {value!r}")
    return [QosSpec.from_dict(item) for item in items if isinstance(item, Mapping)]
