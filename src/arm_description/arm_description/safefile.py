"""Writing files that others may have prepared a trap for: exclusive temp files, then a rename.

A bag folder or an ``--out`` directory can hold entries planted by someone else (a bag that came
from another lab, a shared ``/tmp``): a symbolic link named like the temp file a tool is about to
write, or like its output, would make a plain ``open(path, "w")`` write through the link to any
file the user may write. The functions here never follow a link with a write:

* :func:`create_exclusive` makes a new file under a fresh random name with
  ``O_CREAT | O_EXCL | O_NOFOLLOW`` (it fails instead of opening anything that already exists,
  a symbolic link included) and mode ``0o666`` minus the umask, as ``open(path, "w")`` would.
* :func:`write_replace` writes such a temp file next to the target and renames it over the target
  (``os.replace``: a rename replaces the directory entry, also a symbolic link, and never writes
  through one); with ``refuse_symlink`` (the default) a target that is a symbolic link is refused.
"""

from __future__ import annotations

import contextlib
import os
import secrets
import stat
from pathlib import Path

_FLAGS = (os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0)
          | getattr(os, "O_CLOEXEC", 0))


class UnsafePathError(ValueError):
    """A path is a symbolic link (or otherwise not a plain file) where a tool would write."""


def create_exclusive(directory: str | os.PathLike[str], prefix: str,
                     suffix: str = ".tmp") -> tuple[int, Path]:
    """Create a new empty file ``directory/<prefix><random><suffix>``; return ``(fd, path)``.

    The name is fresh (48 random bits, retried on a collision) and the file is created with
    ``O_EXCL | O_NOFOLLOW``, so nothing that exists already is opened. Raises ``OSError`` when
    the directory cannot be written.
    """
    d = Path(directory)
    for _ in range(100):
        path = d / f"{prefix}{secrets.token_hex(6)}{suffix}"
        try:
            return os.open(path, _FLAGS, 0o666), path
        except FileExistsError:
            continue
    raise FileExistsError(f"{d}: 100 random temp names taken")  # pragma: no cover


def check_not_symlink(path: str | os.PathLike[str], what: str = "") -> None:
    """Raise :class:`UnsafePathError` if ``path`` exists and is a symbolic link or not a regular file."""
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        return
    label = f"{what} {path}" if what else str(path)
    if stat.S_ISLNK(st.st_mode):
        raise UnsafePathError(f"{label}: is a symbolic link; refusing to write through it or replace "
                              "it (give the path of the file itself)")
    if not stat.S_ISREG(st.st_mode):
        raise UnsafePathError(f"{label}: exists and is not a regular file")


def write_replace(path: str | os.PathLike[str], data: str | bytes, *, refuse_symlink: bool = True,
                  fsync: bool = False, what: str = "") -> None:
    """Write ``data`` to ``path`` atomically without following any symbolic link.

    The bytes go to an exclusively created temp file in the same directory (see
    :func:`create_exclusive`), which is then renamed over ``path``. Text is written as UTF-8.
    With ``refuse_symlink`` a ``path`` that is a symbolic link (or a directory, a device...)
    raises :class:`UnsafePathError` and nothing is written. On any error the temp file is removed.
    """
    p = Path(path)
    if refuse_symlink:
        check_not_symlink(p, what)
    raw = data.encode("utf-8") if isinstance(data, str) else bytes(data)
    fd, tmp = create_exclusive(p.parent, f".{p.name}.")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(raw)
            fh.flush()
            if fsync:
                os.fsync(fh.fileno())
        os.replace(tmp, p)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


__all__ = ["UnsafePathError", "check_not_symlink", "create_exclusive", "write_replace"]
