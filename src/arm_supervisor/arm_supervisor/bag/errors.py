"""The bag errors, one class per kind of failure; their messages name the file and what to do.

The command-line tools print them (``error: ...``) instead of tracebacks.
"""

from __future__ import annotations

from typing import Any


class BagError(Exception):
    """A bag cannot be read or written; the message says which file and why."""


class BagNotFoundError(BagError):
    """The bag directory or one of its files does not exist."""


class BagFormatError(BagError):
    """metadata.yaml or the storage file is not what a rosbag2 version-9 MCAP bag contains."""


class BagTruncatedError(BagError):
    """The MCAP file ends early (its writer was killed): ``reindex`` can repair it."""


class BagCorruptError(BagError):
    """Bytes inside the MCAP file are damaged (bad length, checksum or compressed data)."""


class BagUnsafePathError(BagFormatError):
    """A path inside a bag leads outside it: absolute, with ``..``, or a symbolic link.

    Bags come from other people; armlab reads, writes, renames and deletes only plain files and
    folders inside the bag directory and never follows a symbolic link found in a bag.
    """


def short_repr(v: Any) -> str:
    """``repr`` of a metadata value, cut to 60 characters (a crafted value may be huge)."""
    r = repr(v)
    return r if len(r) <= 60 else r[:57] + "..."
