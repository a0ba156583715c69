"""Message definitions and type hashes, read from the installed interface files.

rosbag2 (Jazzy) stores, for every topic, the full ``ros2msg`` text of its type in the MCAP
schema record and the type's RIHS01 hash in the channel metadata and metadata.yaml. Both are
derived here from the ``.msg`` and ``.json`` files that rosidl installs under
``<prefix>/share/<pkg>/msg/``, never typed by hand, so they always match the CDR bytes that
``rclpy.serialization.serialize_message`` produces for the same installation.

The concatenation mirrors ``rosbag2_cpp::LocalMessageDefinitionSource::get_full_text``: the
root file text, then every dependency depth first (each package's dependency *set* in sorted
order, as std::set iterates), each once, after ``"\\n" + "=" * 80 + "\\nMSG: pkg/Type\\n"``.

No rclpy here: this module is pure Python.
"""

from __future__ import annotations

import functools
import json
import os
import re
import sys
from pathlib import Path

SEPARATOR = "=" * 80

# rosbag2's MSG_FIELD_TYPE_REGEX: the type word at the start of each field or constant line.
_FIELD_TYPE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")

# rosbag2's PRIMITIVE_TYPES: words that are not message dependencies.
_PRIMITIVES = frozenset({
    "bool", "byte", "char", "float32", "float64", "int8", "uint8",
    "int16", "uint16", "int32", "uint32", "int64", "uint64", "string",
})

_NAME = r"[a-zA-Z][a-zA-Z0-9_]*"
_TWO_PART = re.compile(rf"^({_NAME})/({_NAME})$")
_THREE_PART = re.compile(rf"^({_NAME})/({_NAME})/({_NAME})$")


class DefinitionNotFoundError(LookupError):
    """No installed interface file for a type name."""


def split_type_name(type_name: str) -> tuple[str, str, str]:
    """``pkg/msg/Type`` or ``pkg/Type`` -> (pkg, "msg", Type)."""
    if match := _THREE_PART.match(type_name):
        return match.group(1), match.group(2), match.group(3)
    if match := _TWO_PART.match(type_name):
        return match.group(1), "msg", match.group(2)
    raise ValueError(f"not a ROS interface type name: {type_name!r}")


def _prefixes() -> list[Path]:
    """Install prefixes in ament's lookup order, then this interpreter's (the venv)."""
    found = [Path(p) for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    found.append(Path(sys.prefix))
    return found


def interface_file(type_name: str, suffix: str) -> Path:
    """The installed ``<Type><suffix>`` file (``.msg`` or ``.json``) of a type."""
    pkg, kind, name = split_type_name(type_name)
    for prefix in _prefixes():
        candidate = prefix / "share" / pkg / kind / f"{name}{suffix}"
        if candidate.is_file():
            return candidate
    raise DefinitionNotFoundError(f"no {suffix} file for {type_name} under {_prefixes()}")


@functools.cache
def _msg_text(type_name: str) -> str:
    # Read as bytes and decode: rosbag2 copies the file byte for byte (no newline translation).
    return interface_file(type_name, ".msg").read_bytes().decode("utf-8")


def dependencies(text: str, package: str) -> list[str]:
    """Message types a .msg text refers to, as written (qualified with ``package`` if bare)."""
    found: set[str] = set()
    for match in _FIELD_TYPE.finditer(text):
        word = match.group(1)
        if word in _PRIMITIVES:
            continue
        found.add(word if "/" in word else f"{package}/{word}")
    return sorted(found)


@functools.cache
def message_definition(type_name: str) -> str:
    """The rosbag2 ``ros2msg`` schema text of ``type_name`` (e.g. ``sensor_msgs/msg/Image``)."""
    seen: set[str] = set()

    def expand(name: str) -> str:
        text = _msg_text(name)
        for dep in dependencies(text, split_type_name(name)[0]):
            if dep in seen:
                continue
            seen.add(dep)
            text += f"\n{SEPARATOR}\nMSG: {dep}\n" + expand(dep)
        return text

    return expand(type_name)


@functools.cache
def type_hash(type_name: str) -> str | None:
    """The ``RIHS01_...`` type description hash from the installed ``<Type>.json``, if any."""
    try:
        path = interface_file(type_name, ".json")
    except DefinitionNotFoundError:
        return None
    canonical = "/".join(split_type_name(type_name))
    for entry in json.loads(path.read_text("utf-8")).get("type_hashes", []):
        if entry.get("type_name") == canonical:
            return str(entry["hash_string"])
    return None
