"""safefile: exclusive temp files and rename-over writes never follow a planted link."""

from __future__ import annotations

import os
import stat
from pathlib import Path

import pytest

from arm_description.safefile import UnsafePathError, check_not_symlink, create_exclusive, write_replace


def test_write_replace_creates_and_replaces_with_the_umask_mode(tmp_path: Path) -> None:
    target = tmp_path / "out.yaml"
    write_replace(target, "one\n")
    assert target.read_text() == "one\n"
    write_replace(target, b"two\n", fsync=True)
    assert target.read_bytes() == b"two\n"
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE(target.stat().st_mode) == 0o666 & ~umask  # as open(path, "w") would
    assert sorted(os.listdir(tmp_path)) == ["out.yaml"]  # no temp file left


def test_links_and_non_files_are_refused_and_nothing_is_written(tmp_path: Path) -> None:
    victim = tmp_path / "victim"
    victim.write_text("precious\n")
    link = tmp_path / "out.yaml"
    link.symlink_to(victim)
    with pytest.raises(UnsafePathError, match="symbolic link"):
        write_replace(link, "evil\n", what="--out")
    assert victim.read_text() == "precious\n" and link.is_symlink()
    (tmp_path / "adir").mkdir()
    with pytest.raises(UnsafePathError, match="not a regular file"):
        check_not_symlink(tmp_path / "adir")
    check_not_symlink(tmp_path / "missing")  # a new file is fine
    write_replace(link, "replaced\n", refuse_symlink=False)  # the link itself is replaced
    assert not link.is_symlink() and link.read_text() == "replaced\n" and victim.read_text() == "precious\n"


def test_create_exclusive_never_opens_an_existing_entry(tmp_path: Path) -> None:
    fds = [create_exclusive(tmp_path, "x.") for _ in range(20)]
    names = {p.name for _fd, p in fds}
    assert len(names) == 20 and all(n.startswith("x.") and n.endswith(".tmp") for n in names)
    for fd, _p in fds:
        os.close(fd)
    with pytest.raises(FileNotFoundError):
        create_exclusive(tmp_path / "nodir", "x.")


def test_a_failed_write_leaves_no_temp_file(tmp_path: Path) -> None:
    with pytest.raises(IsADirectoryError):
        (tmp_path / "d").mkdir() or write_replace(tmp_path / "d", "x", refuse_symlink=False)
    assert sorted(os.listdir(tmp_path)) == ["d"]
