"""QoS profiles in rosbag2's metadata form (``offered_qos_profiles``), and the policy names.

The policy tables are the one definition in armlab of the rmw enum values' names (index =
the enum value, as rclpy's ``QoS*Policy`` and rosbag2 version 8 number them): the recorder
converts the publishers' offers with them and ``topic`` offers them as ``--qos-*`` choices.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from arm_description.yamlload import safe_yaml

from .errors import BagFormatError
from .yamlfmt import yaml_lines

INFINITE_SEC, INFINITE_NSEC = 9223372036, 854775807  # RMW_DURATION_INFINITE as rosbag2 writes it

#: policy names by rmw enum value ('' where the value is retired: liveliness manual_by_node)
HISTORY = ("system_default", "keep_last", "keep_all", "unknown")
RELIABILITY = ("system_default", "reliable", "best_effort", "unknown", "best_available")
DURABILITY = ("system_default", "transient_local", "volatile", "unknown", "best_available")
LIVELINESS = ("system_default", "automatic", "", "manual_by_topic", "unknown", "best_available")


def policy_name(names: Sequence[str], value: int) -> str:
    """Name of the policy enum ``value`` in ``names`` (one of the tables above); 'unknown' if it has none."""
    return names[value] if 0 <= value < len(names) and names[value] else "unknown"


@dataclass(frozen=True)
class QosProfile:
    """One offered QoS profile as rosbag2 stores it (version 9: policies by name)."""

    history: str = "keep_last"
    depth: int = 10
    reliability: str = "reliable"
    durability: str = "volatile"
    deadline: tuple[int, int] = (0, 0)
    lifespan: tuple[int, int] = (0, 0)
    liveliness: str = "system_default"
    liveliness_lease_duration: tuple[int, int] = (0, 0)
    avoid_ros_namespace_conventions: bool = False

    def as_dict(self) -> dict[str, Any]:
        """Return the mapping rosbag2 writes, in its key order."""
        def t(v: tuple[int, int]) -> dict[str, int]:
            return {"sec": int(v[0]), "nsec": int(v[1])}

        return {"history": self.history, "depth": int(self.depth), "reliability": self.reliability,
                "durability": self.durability, "deadline": t(self.deadline), "lifespan": t(self.lifespan),
                "liveliness": self.liveliness,
                "liveliness_lease_duration": t(self.liveliness_lease_duration),
                "avoid_ros_namespace_conventions": bool(self.avoid_ros_namespace_conventions)}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> QosProfile:
        """Parse a version-8 (integer policies) or version-9 (named policies) mapping."""
        def pol(key: str, names: Sequence[str]) -> str:
            v = d.get(key, "unknown")
            if isinstance(v, bool):
                raise BagFormatError(f"QoS {key}: {v!r} is not a policy")
            if isinstance(v, int):
                return policy_name(names, v)
            return str(v).lower()

        def dur(key: str) -> tuple[int, int]:
            v = d.get(key) or {}
            return int(v.get("sec", 0)), int(v.get("nsec", 0))

        return cls(history=pol("history", HISTORY), depth=int(d.get("depth", 0)),
                   reliability=pol("reliability", RELIABILITY), durability=pol("durability", DURABILITY),
                   deadline=dur("deadline"), lifespan=dur("lifespan"),
                   liveliness=pol("liveliness", LIVELINESS),
                   liveliness_lease_duration=dur("liveliness_lease_duration"),
                   avoid_ros_namespace_conventions=bool(d.get("avoid_ros_namespace_conventions", False)))


def dump_qos_profiles(profiles: Sequence[QosProfile]) -> str:
    """Return the ``offered_qos_profiles`` channel metadata string (yaml-cpp ``YAML::Dump`` layout)."""
    if not profiles:
        return "[]"
    return "\n".join(yaml_lines([p.as_dict() for p in profiles], 0))


def parse_qos_profiles(value: Any, *, where: str = "offered_qos_profiles") -> list[QosProfile]:
    """Parse QoS profiles from a YAML string (channel metadata, metadata v<=8) or a list (v9)."""
    import yaml

    if value in (None, "", []):
        return []
    if isinstance(value, str):
        try:
            value = safe_yaml(value)
        except (yaml.YAMLError, RecursionError) as exc:
            raise BagFormatError(f"{where}: not valid YAML ({exc})") from None
        if value is None:
            return []
    if not isinstance(value, list) or not all(isinstance(x, dict) for x in value):
        raise BagFormatError(f"{where}: expected a list of QoS mappings, got {type(value).__name__}")
    try:
        return [QosProfile.from_dict(x) for x in value]
    except (TypeError, ValueError, AttributeError) as exc:
        raise BagFormatError(f"{where}: malformed QoS profile ({exc})") from None
