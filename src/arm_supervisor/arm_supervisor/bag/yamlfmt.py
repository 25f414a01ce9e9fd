"""YAML as rosbag2 writes it (yaml-cpp's block layout); reading: :mod:`arm_description.yamlload`."""

from __future__ import annotations

import json
import re
from typing import Any


def _yaml_scalar(v: Any) -> str:
    """Format a scalar the way yaml-cpp emits it (plain where safe, double-quoted otherwise)."""
    if v is None:
        return "~"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    s = str(v)
    if s == "":
        return '""'
    special = {"~", "null", "true", "false", "yes", "no", "on", "off", "y", "n"}
    if (re.fullmatch(r"[A-Za-z_/][A-Za-z0-9_/.\-]*", s) and s.lower() not in special):
        return s
    return json.dumps(s)


def yaml_lines(obj: Any, indent: int) -> list[str]:
    """Block-style YAML lines in yaml-cpp's layout (sequences indented under their key)."""
    pad = " " * indent
    out: list[str] = []
    if isinstance(obj, dict):
        for k, v in obj.items():
            if (isinstance(v, dict) and v) or (isinstance(v, list) and v):
                out.append(f"{pad}{k}:")
                out.extend(yaml_lines(v, indent + 2))
            elif isinstance(v, (dict, list)):
                out.append(f"{pad}{k}: {'{}' if isinstance(v, dict) else '[]'}")
            else:
                out.append(f"{pad}{k}: {_yaml_scalar(v)}")
    elif isinstance(obj, list):
        for item in obj:
            sub = yaml_lines(item, indent + 2)
            if isinstance(item, (dict, list)) and item:
                out.append(f"{pad}- {sub[0].lstrip()}")
                out.extend(sub[1:])
            else:
                out.append(f"{pad}- {_yaml_scalar(item)}")
    else:
        out.append(pad + _yaml_scalar(obj))
    return out
