"""What reading a bag gave, file by file: messages recovered and why anything was skipped."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any


@dataclass
class FileReport:
    """What reading one file gave."""

    path: str
    listed: bool  # in metadata.yaml (False: the file a crash left, or a lone .mcap)
    label: str = ""
    messages: int = 0  # messages read (before topic filtering; chunks a time window skips
    # are not read, so not counted)
    complete: bool = False
    skipped_chunks: int = 0
    reason: str = ""  # why it is not complete ("" when complete)


@dataclass
class ReadReport:
    """Files read, files partial, messages recovered, and why anything was skipped."""

    path: str
    files: list[FileReport] = field(default_factory=list)

    @property
    def files_read(self) -> list[str]:
        return [f.path for f in self.files]

    @property
    def files_partial(self) -> list[FileReport]:
        return [f for f in self.files if not f.complete]

    @property
    def messages_recovered(self) -> int:
        return sum(f.messages for f in self.files)

    @property
    def partial(self) -> bool:
        return bool(self.files_partial)

    def skipped_line(self) -> str:
        """One line saying what was skipped ("" when every file was complete)."""
        parts = [f"{Path(f.path).name}: {f.reason}" for f in self.files_partial]
        if not parts:
            return ""
        return (f"skipped: {len(parts)} of {len(self.files)} file(s) partial "
                f"({'; '.join(parts)}); {self.messages_recovered} messages recovered")

    def to_dict(self) -> dict[str, Any]:
        return {
            "path": self.path,
            "files_read": len(self.files),
            "files_partial": [
                {"path": f.path, "messages": f.messages, "reason": f.reason}
                for f in self.files_partial
            ],
            "messages_recovered": self.messages_recovered,
        }
