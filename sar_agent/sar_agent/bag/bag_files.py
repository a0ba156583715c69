"""Which files a bag is made of, in reading order, from metadata.yaml and the folder (no rclpy).

A bag folder's files are the ones metadata.yaml lists, in order, then any ``.mcap`` in the
folder that it does not list yet, such as the file that was open when the recorder died; a
single ``.mcap`` file is a bag of one file.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from .common import METADATA_FILE, METADATA_KEY, BagError, file_index


@dataclass(frozen=True)
class BagFile:
    """One file of a bag, with what metadata.yaml says of it (if it lists it)."""

    path: Path
    listed: bool
    start_ns: int | None = None  # from metadata.yaml, to skip files outside a time window
    end_ns: int | None = None
    count: int | None = None


def read_metadata(folder: Path) -> dict[str, Any] | None:
    """The ``rosbag2_bagfile_information`` mapping of a bag folder (None if it has none)."""
    path = folder / METADATA_FILE
    if not path.is_file():
        return None
    try:
        info = yaml.safe_load(path.read_text("utf-8"))[METADATA_KEY]
    except (OSError, UnicodeDecodeError, yaml.YAMLError, KeyError, TypeError) as exc:
        raise BagError(f"{path}: not a rosbag2 metadata file ({exc.__class__.__name__})") from exc
    if not isinstance(info, dict):
        raise BagError(f"{path}: not a rosbag2 metadata file")
    return info


def _listed_files(folder: Path, info: Mapping[str, Any]) -> list[BagFile]:
    timing = {str(f.get("path")): f for f in info.get("files") or [] if isinstance(f, dict)}
    names = list(info.get("relative_file_paths") or timing.keys())
    out: list[BagFile] = []
    for name in names:
        entry = timing.get(str(name))
        if entry is None:
            out.append(BagFile(folder / name, True))
            continue
        try:
            start = int(entry["starting_time"]["nanoseconds_since_epoch"])
            end = start + int(entry["duration"]["nanoseconds"])
            count = int(entry["message_count"])
        except (KeyError, TypeError, ValueError) as exc:
            raise BagError(f"{folder / METADATA_FILE}: bad files entry for {name}") from exc
        out.append(BagFile(folder / name, True, start, end, count))
    return out


def bag_files(path: str | Path) -> list[BagFile]:
    """The files of a bag in reading order (raises BagError if ``path`` is not a bag)."""
    root = Path(path)
    if root.is_file():
        return [BagFile(root, False)]
    if not root.is_dir():
        raise BagError(f"{root}: no such bag (not a folder or .mcap file)")
    info = read_metadata(root)
    listed = _listed_files(root, info) if info is not None else []
    known = {f.path.name for f in listed}
    extra = sorted((p for p in root.glob("*.mcap") if p.name not in known),
                   key=lambda p: (file_index(p), p.name))
    if info is None and not extra:
        raise BagError(f"{root}: not a bag (no {METADATA_FILE} and no .mcap files)")
    files = listed + [BagFile(p, False) for p in extra]
    if all(file_index(f.path) >= 0 for f in files):
        # <bag>_<i>.mcap: index order is recording order, also for a file a crash left
        # before an appended run added higher-numbered ones (sort is stable otherwise).
        files.sort(key=lambda f: file_index(f.path))
    return files
