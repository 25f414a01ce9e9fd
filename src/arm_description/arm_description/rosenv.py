"""The network rule for ROS processes (docs/DESIGN.md section 3), as code.

DDS discovery multicasts out of the machine by default. Every ROS process armlab starts must
run with ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` (or an explicit unicast setup with
``ROS_STATIC_PEERS`` for a lab network) and a ``ROS_DOMAIN_ID`` of its own (not the default 0).
:func:`require_network_env` refuses anything else; the process manager and the test harness
call it before they start a ROS process.

This module knows nothing of ROS.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, MutableMapping

ALLOWED_RANGES = ("LOCALHOST", "OFF")


class NetworkPolicyError(RuntimeError):
    """A ROS process would start with discovery that can leave the machine."""


def network_env_problem(env: Mapping[str, str] | None = None) -> str | None:
    """Return why ``env`` breaks the network rule, or None when it complies."""
    env = os.environ if env is None else env
    rng = env.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "")
    if rng not in ALLOWED_RANGES:
        return (
            f"ROS_AUTOMATIC_DISCOVERY_RANGE={rng or '<unset>'}: must be LOCALHOST (or OFF with "
            "ROS_STATIC_PEERS) so that DDS discovery never leaves this machine; "
            "source tools/ros_env.sh or run through make"
        )
    dom = env.get("ROS_DOMAIN_ID", "")
    if not dom:
        return "ROS_DOMAIN_ID is unset: every ROS process needs a domain of its own (1..101)"
    try:
        value = int(dom)
    except ValueError:
        return f"ROS_DOMAIN_ID={dom!r}: must be an integer in 1..101"
    if not 1 <= value <= 101:
        return f"ROS_DOMAIN_ID={dom}: must be in 1..101 (0 is the shared default)"
    return None


def require_network_env(env: Mapping[str, str] | None = None) -> None:
    """Raise :class:`NetworkPolicyError` unless ``env`` complies with the network rule."""
    problem = network_env_problem(env)
    if problem is not None:
        raise NetworkPolicyError(f"refusing to start a ROS process: {problem}")


def apply_defaults(env: MutableMapping[str, str], domain_id: int) -> MutableMapping[str, str]:
    """Set the localhost discovery range and ``domain_id`` where ``env`` lacks them."""
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env.setdefault("ROS_DOMAIN_ID", str(domain_id))
    env.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    return env
