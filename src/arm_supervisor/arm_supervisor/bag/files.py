"""The files of a bag directory, read and written without trusting it.

Bags come from other people (docs/RECORDING.md, "Bags from other people"): every storage path
must stay inside the bag directory, no symbolic link in a bag is followed (:func:`bag_member`,
``O_NOFOLLOW``), and files are written only as fresh exclusively created temp files renamed
into place.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path
from typing import Any

from arm_description.safefile import UnsafePathError, write_replace

from .errors import BagFormatError, BagNotFoundError, BagUnsafePathError, short_repr


def resolve_bag(path: str | os.PathLike[str]) -> Path:
    """Return the bag directory of ``path`` (a bag directory, or a file inside one)."""
    p = Path(path)
    if not p.exists():
        raise BagNotFoundError(f"{p}: no such bag directory")
    if p.is_file():
        p = p.parent
    return p


def bag_member(d: Path, rel: Any, *, where: str = "relative_file_paths") -> Path:
    """Return ``d / rel`` after checking it stays inside the bag directory ``d``.

    A bag's own list of its files is not trusted: ``rel`` must be a relative path without ``..``
    that resolves (``os.path.realpath``) inside ``d``, and the file must be a regular file that is
    not a symbolic link (links in a bag are refused outright, also when they point inside).
    Raises :class:`BagUnsafePathError`, :class:`BagFormatError` or :class:`BagNotFoundError`;
    nothing outside ``d`` is opened to find out.
    """
    mpath = d / "metadata.yaml"
    if not isinstance(rel, str) or not rel or "\x00" in rel:
        raise BagFormatError(f"{mpath}: {where}: {short_repr(rel)} is not a file name")
    if os.path.isabs(rel):
        raise BagUnsafePathError(f"{mpath}: {where}: {short_repr(rel)} is an absolute path; a bag's files "
                                 "must be inside its directory (refused, nothing read)")
    if ".." in Path(rel).parts:
        raise BagUnsafePathError(f"{mpath}: {where}: {short_repr(rel)} climbs out of the bag with '..' "
                                 "(refused, nothing read)")
    p = d / rel
    real_d = os.path.realpath(d)
    real_p = os.path.realpath(p)
    if os.path.commonpath([real_d, real_p]) != real_d:
        raise BagUnsafePathError(f"{mpath}: {where}: {short_repr(rel)} leads outside the bag through a "
                                 "symbolic link (refused, nothing read)")
    try:
        st = os.lstat(p)
    except FileNotFoundError:
        raise BagNotFoundError(f"{p}: listed in metadata.yaml but missing") from None
    except OSError as exc:
        raise BagNotFoundError(f"{p}: cannot read ({exc.strerror})") from None
    if stat.S_ISLNK(st.st_mode):
        raise BagUnsafePathError(f"{p}: is a symbolic link; armlab does not follow links inside a bag "
                                 "(replace the link by the file)")
    if not stat.S_ISREG(st.st_mode):
        raise BagFormatError(f"{p}: listed in metadata.yaml but not a regular file")
    return p


def read_plain_file(path: Path, max_bytes: int | None = None) -> bytes:
    """Read a regular file without following a symbolic link (``O_NOFOLLOW``, then ``fstat``).

    A link, a FIFO or a device is refused before a byte is read (a FIFO would block, a link may
    point anywhere); so is a file longer than ``max_bytes``.
    """
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_NONBLOCK", 0)
                     | getattr(os, "O_CLOEXEC", 0))
    except OSError as exc:
        if os.path.islink(path):
            raise BagUnsafePathError(f"{path}: is a symbolic link; armlab does not follow links inside "
                                     "a bag (replace the link by the file)") from None
        raise BagNotFoundError(f"{path}: cannot read ({exc.strerror})") from None
    with os.fdopen(fd, "rb") as fh:
        st = os.fstat(fh.fileno())
        if not stat.S_ISREG(st.st_mode):
            raise BagFormatError(f"{path}: not a regular file")
        if max_bytes is not None and st.st_size > max_bytes:
            raise BagFormatError(f"{path}: {st.st_size} bytes, more than the {max_bytes} armlab reads")
        try:
            return fh.read()
        except OSError as exc:
            raise BagNotFoundError(f"{path}: cannot read ({exc.strerror})") from None


def write_bag_file(path: Path, text: str) -> None:
    """Write a file of a bag through an exclusively created temp file renamed over it.

    The temp file gets a fresh random name (``O_CREAT | O_EXCL | O_NOFOLLOW``), so an entry
    planted under the old fixed name ``metadata.yaml.tmp`` (or any other) is never opened, and
    the rename replaces a symbolic link ``metadata.yaml`` instead of writing through it.
    """
    try:
        write_replace(path, text, refuse_symlink=True, what="bag file")
    except UnsafePathError as exc:
        raise BagUnsafePathError(str(exc)) from None


def plain_files_size(d: Path) -> int:
    """Bytes of the regular files directly in ``d`` (symbolic links are not followed)."""
    total = 0
    with os.scandir(d) as it:
        for e in it:
            if e.is_file(follow_symlinks=False):
                total += e.stat(follow_symlinks=False).st_size
    return total
