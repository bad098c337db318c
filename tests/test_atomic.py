"""Atomic writes: the content lands whole, no temp file stays behind, the mode is a normal one."""

from __future__ import annotations

import os
import stat
from pathlib import Path

import pytest

from graspbench_core.atomic import atomic_path, atomic_write_bytes, atomic_write_text


def test_atomic_write_has_the_mode_open_would_give(tmp_path: Path) -> None:
    mask = os.umask(0o022)
    os.umask(mask)
    reference = tmp_path / "plain.txt"
    reference.write_text("x")
    path = tmp_path / "sub" / "a.json"
    atomic_write_text(path, "{}\n")
    assert path.read_text() == "{}\n"
    assert stat.S_IMODE(path.stat().st_mode) == stat.S_IMODE(reference.stat().st_mode)
    assert stat.S_IMODE(path.stat().st_mode) == 0o666 & ~mask
    assert sorted(p.name for p in path.parent.iterdir()) == ["a.json"]


def test_a_failed_write_keeps_the_old_file_and_leaves_no_temp(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = tmp_path / "b.bin"
    atomic_write_bytes(path, b"old")

    def no_space(fd: int) -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "fsync", no_space)
    with pytest.raises(OSError, match="No space left"):
        atomic_write_bytes(path, b"new")
    assert path.read_bytes() == b"old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b.bin"]


def test_atomic_path_gives_writers_a_file_name_and_renames_only_on_success(
    tmp_path: Path,
) -> None:
    """For writers that need a name (an encoder, an exporter): the temp name keeps the suffix
    (the writer picks its format from it), the target appears only when the block succeeds,
    and a failed block leaves the old file and no temp file."""
    target = tmp_path / "out" / "replay.gif"
    with atomic_path(target) as tmp:
        assert tmp.parent == target.parent and tmp.suffix == ".gif" and tmp != target
        assert not target.exists()
        tmp.write_bytes(b"first")
    assert target.read_bytes() == b"first"
    assert stat.S_IMODE(target.stat().st_mode) == 0o666 & ~_umask()
    with pytest.raises(RuntimeError, match="encoder failed"), atomic_path(target) as tmp:
        tmp.write_bytes(b"half")
        raise RuntimeError("encoder failed")
    assert target.read_bytes() == b"first"
    assert sorted(p.name for p in target.parent.iterdir()) == ["replay.gif"]


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask
