"""Parameter files as ROS reads them: nested mappings are dotted names (``randomize.latency``)."""

from __future__ import annotations

from typing import Any


def flatten(parameters: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    flat: dict[str, Any] = {}
    for key, value in parameters.items():
        if isinstance(value, dict):
            flat.update(flatten(value, f"{prefix}{key}."))
        else:
            flat[f"{prefix}{key}"] = value
    return flat
