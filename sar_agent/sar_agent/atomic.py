"""Files that matter, written so a crash never leaves them unreadable (pure: no ROS, no torch).

One helper for every file a run keeps: the checkpoint, the replay journal's segments, the CSV
logs and JSON summaries, the bag's metadata.yaml. The data goes to a hidden temp file in the same
folder, is fsynced, renamed over the target (atomic on one filesystem) and the folder fsynced
(POSIX needs that for the rename itself to last). A reader sees the old file or the new one, even
after SIGKILL or a power loss. A write that fails for lack of space or permission raises
``WriteError``, which names the file, the free space and what to do.
"""

from __future__ import annotations

import errno
import os
import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import BinaryIO

TEMP_SUFFIX = ".tmp"


class WriteError(OSError):
    """A file could not be written; the message names it and says what to do."""

    def __str__(self) -> str:  # the message alone (OSError would add "[Errno 28]" and the file again)
        return self.strerror or super().__str__()


def fsync_path(path: Path) -> None:
    """fsync a file's data, or a directory's entries.

    The descriptor is opened and closed here, inside one try/finally: a Ctrl-C that lands just
    after the close returned then propagates without a second close of a reused number.
    """
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def free_space(folder: Path) -> str:
    try:
        return f"{shutil.disk_usage(folder).free / 2**20:.1f} MiB free"
    except OSError:
        return "free space unknown"


def explain(error: OSError, path: Path) -> WriteError:
    """A WriteError for a failed write of ``path``: which file, how much room, what to do."""
    folder = path.parent
    if error.errno in (errno.ENOSPC, errno.EDQUOT):
        advice = (f"no space left on the device of {folder} ({free_space(folder)}): free some space or point "
                  "the run elsewhere (output_dir, bag_dir), then start it again; a training run resumes")
    elif error.errno in (errno.EACCES, errno.EPERM, errno.EROFS):
        advice = f"no permission to write in {folder}: make it writable or choose another folder"
    else:
        advice = f"{error.strerror or error} ({free_space(folder)})"
    wrapped = WriteError(error.errno, f"cannot write {path}: {advice}")
    wrapped.filename = str(path)
    return wrapped


def write_atomically(path: Path, write: Callable[[Path], None], fsync: bool = True) -> None:
    """``write(temp_path)`` fills a temp file beside ``path``, which then replaces ``path``.

    ``write`` gets the temp file's name (torch.save wants a name: through a Python file object
    its C++ writer calls back into Python, and a Ctrl-C landing there comes out as a RuntimeError
    instead of KeyboardInterrupt). On any failure the temp file is removed and ``path`` is left
    as it was.
    """
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, temp_name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=TEMP_SUFFIX)
    except OSError as error:
        raise explain(error, path) from error
    temp = Path(temp_name)
    try:
        # Closed at once and never again: with the descriptor kept open across the write, a Ctrl-C
        # arriving just after its close returned made the clean-up close it twice (EBADF).
        os.close(fd)
        write(temp)
        if fsync:
            fsync_path(temp)
        os.replace(temp, path)
    except BaseException as error:
        temp.unlink(missing_ok=True)
        if isinstance(error, OSError) and not isinstance(error, WriteError):
            raise explain(error, path) from error
        raise
    if fsync:
        fsync_path(path.parent)


def write_bytes_atomically(path: Path, fill: Callable[[BinaryIO], None], fsync: bool = True) -> None:
    """``fill(handle)`` writes into an open binary temp file (numpy's savez, a CSV writer ...)."""
    def write(temp: Path) -> None:
        with temp.open("wb") as handle:
            fill(handle)
    write_atomically(path, write, fsync)


def write_text_atomically(path: Path, text: str, fsync: bool = True) -> None:
    write_atomically(path, lambda temp: temp.write_text(text, encoding="utf-8"), fsync)


def leftover_temp_files(path: Path) -> list[Path]:
    """Temp files of writes of ``path`` that never finished (a kill between create and clean-up)."""
    return sorted(Path(path).parent.glob(f".{Path(path).name}.*{TEMP_SUFFIX}"))
