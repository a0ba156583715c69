"""sar_agent.atomic: the one crash-safe write, and what a failed write says (no ROS)."""

from __future__ import annotations

import errno
from pathlib import Path

import pytest

from sar_agent.atomic import WriteError, leftover_temp_files, write_atomically, write_text_atomically


def test_a_write_replaces_the_file_whole(tmp_path: Path) -> None:
    path = tmp_path / "nested" / "summary.json"
    write_text_atomically(path, "old")
    write_text_atomically(path, "new")
    assert path.read_text() == "new" and leftover_temp_files(path) == []


@pytest.mark.parametrize("code, says", [(errno.ENOSPC, "no space left on the device of"),
                                        (errno.EACCES, "no permission to write in")])
def test_a_full_or_forbidden_disk_names_the_file_the_space_and_the_remedy(tmp_path: Path, code: int,
                                                                          says: str) -> None:
    path = tmp_path / "checkpoint.pt"
    write_text_atomically(path, "previous")

    def fail(temp: Path) -> None:
        temp.write_text("half")
        raise OSError(code, "simulated")

    with pytest.raises(WriteError) as caught:
        write_atomically(path, fail)
    message = str(caught.value)
    assert f"cannot write {path}" in message and says in message and caught.value.errno == code
    if code == errno.ENOSPC:
        assert "MiB free" in message and "resumes" in message
    assert path.read_text() == "previous" and leftover_temp_files(path) == []  # untouched, nothing left over


def test_an_interrupt_is_not_turned_into_a_write_error(tmp_path: Path) -> None:
    def interrupted(_temp: Path) -> None:
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        write_atomically(tmp_path / "f", interrupted)
    assert list(tmp_path.iterdir()) == []
