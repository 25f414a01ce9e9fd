"""ROS parameter files that give a node exactly the values meant, without ROS.

``-p key:=value`` on a command line is parsed by rcl as YAML: ``runs/a #b`` loses `` #b`` (a comment),
``20261216`` becomes an integer, ``true`` a bool. A parameter file written by :func:`params_yaml`
avoids that: every string is written quoted (rcl types any quoted scalar as a string; plain
``yaml.safe_dump`` is not enough, since it leaves ``1e3`` plain, which YAML 1.1 reads as a string
but rcl as a double), numbers, bools and lists as themselves.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import yaml


class _QuotedDumper(yaml.SafeDumper):
    """SafeDumper that quotes every string (single quotes, double where single cannot hold it)."""


def _quoted_str(dumper: yaml.SafeDumper, data: str) -> yaml.ScalarNode:
    return dumper.represent_scalar("tag:yaml.org,2002:str", data, style="'")


_QuotedDumper.add_representer(str, _quoted_str)


def params_yaml(node: str, params: Mapping[str, Any]) -> str:
    """Return the ``--params-file`` text that gives ``node`` the values ``params``, each with its own type."""
    return str(yaml.dump({node: {"ros__parameters": dict(params)}}, Dumper=_QuotedDumper,
                         default_flow_style=False, sort_keys=False, allow_unicode=True, width=2**31 - 1))
