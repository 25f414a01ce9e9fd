"""A reader of foxglove.FrameTransforms payloads for the live-view tests (protobuf is not installed).

The wire format read directly: FrameTransforms{1: FrameTransform[]}, FrameTransform{1: Timestamp{1:
sec, 2: nsec}, 2: parent_frame_id, 3: child_frame_id, 4: Vector3{1..3: double}, 5: Quaternion{1..4:
double}} (foxglove's schemas); proto3 omits zero fields, read here as their defaults.
"""

from __future__ import annotations

import struct
from typing import Any


def _varint(b: bytes, i: int) -> tuple[int, int]:
    out = shift = 0
    while True:
        c = b[i]
        i += 1
        out |= (c & 0x7F) << shift
        shift += 7
        if c < 0x80:
            return out, i


def fields(b: bytes) -> dict[int, list[Any]]:
    """Field number -> values of one protobuf message (varint, fixed64 as double, bytes, fixed32)."""
    out: dict[int, list[Any]] = {}
    i = 0
    while i < len(b):
        key, i = _varint(b, i)
        num, wt = key >> 3, key & 7
        v: Any
        if wt == 0:
            v, i = _varint(b, i)
        elif wt == 1:
            v = struct.unpack_from("<d", b, i)[0]
            i += 8
        elif wt == 2:
            n, i = _varint(b, i)
            v = b[i:i + n]
            i += n
        elif wt == 5:
            v = b[i:i + 4]
            i += 4
        else:
            raise ValueError(f"wire type {wt}")
        out.setdefault(num, []).append(v)
    return out


def decode_frame_transforms(b: bytes) -> list[dict[str, Any]]:
    """Return the transforms of a FrameTransforms payload: stamp, parent, child, t (xyz), q (xyzw)."""
    out = []
    for raw in fields(b).get(1, []):
        f = fields(raw)
        ts = fields(f.get(1, [b""])[0])
        tr = fields(f.get(4, [b""])[0])
        rot = fields(f.get(5, [b""])[0])
        out.append({"stamp": (ts.get(1, [0])[0], ts.get(2, [0])[0]),
                    "parent": f[2][0].decode(), "child": f[3][0].decode(),
                    "t": tuple(tr.get(k, [0.0])[0] for k in (1, 2, 3)),
                    "q": tuple(rot.get(k, [0.0])[0] for k in (1, 2, 3, 4))})
    return out
