"""One bridge per graph: the rule that two bridges never both drive the arm (ROS-free logic).

Before it opens the backend or publishes anything, the ``daq_bridge`` node listens for
``discovery_wait`` s on /joint_states and /arm/status (:data:`BRIDGE_TOPICS`):

* a message from anyone is another live bridge (or a replay of one): :class:`OtherBridge`;
* a publisher that stays silent is waited for, at most :data:`SILENT_PEER_WAIT` s, to leave the
  graph (a bridge killed a moment ago stays in DDS discovery until its lease ends), then
  :class:`OtherBridge` too.

The refusal names the other bridge's node (``/arm2/daq_bridge``). DDS discovery may list an
endpoint before its node's name (rmw_dds_common's graph cache then reports a placeholder,
:data:`UNNAMED_MARKERS`); the refusal waits up to :data:`NAME_WAIT` s more for the name, and if it is
still missing says so (:data:`UNNAMED`) instead of printing the placeholder as a node.

Activation is refused while another publisher of those topics exists, whenever it is found. The
node supplies the ROS parts (an executor step, the graph query, the subscriptions' arrivals) to
:func:`wait_alone`; this module never imports rclpy.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any

from arm_description import interfaces as ifc

#: the topics only a bridge publishes
BRIDGE_TOPICS = (ifc.JOINT_STATES, ifc.STATUS)
#: how long a silent publisher of the bridge's topics may stay on the graph before the bridge refuses
#: to start (s): a bridge killed a moment ago stays there until its DDS lease (20 s) runs out
SILENT_PEER_WAIT = 25.0
#: how long to listen for another bridge before starting (s). With armlab's Fast DDS profile (every
#: armlab process runs with it: announcements every 0.5 s) an existing bridge was found 0.06 to 0.72 s
#: after start (20 trials, idle and at load 7); a participant on Fast DDS's default profile (every
#: 3 s) 0.01 to 2.74 s: use discovery_wait 3.5 beside such neighbours. Activation is refused while
#: another bridge is seen, whenever it is found.
DISCOVERY_WAIT = 1.5


#: the node names and namespaces rmw_dds_common (jazzy, graph_cache.cpp) reports for an endpoint whose
#: node it does not know (yet): a ROS participant whose node list has not arrived
#: (``_NODE_NAME_UNKNOWN_``, ``_NODE_NAMESPACE_UNKNOWN_``) or a participant not (yet) known as a
#: ROS one (``_CREATED_BY_BARE_DDS_APP_`` for both)
UNNAMED_MARKERS = frozenset({"_NODE_NAME_UNKNOWN_", "_NODE_NAMESPACE_UNKNOWN_", "_CREATED_BY_BARE_DDS_APP_"})
#: what a refusal says for such an endpoint
UNNAMED = "a bridge whose node name is not yet known"
#: how long a refusal waits for the name of an unnamed other bridge (s). Measured: a publisher's node
#: name arrived 0.01 to 0.42 s after its endpoint was first listed (12 trials, armlab's discovery
#: profile, a node in a fresh process seen by an observer process polling every 2 ms; the endpoint
#: was listed unnamed first in every trial)
NAME_WAIT = 2.0


class OtherBridge(RuntimeError):
    """Another bridge (a publisher of /joint_states or /arm/status) is on the graph."""


class StartInterrupted(RuntimeError):
    """A signal arrived while the node was still starting."""


def node_name(info: Any) -> str:
    """``/namespace/name`` of an endpoint's node (:data:`UNNAMED` while discovery does not know it)."""
    if info.node_name in UNNAMED_MARKERS or info.node_namespace in UNNAMED_MARKERS or not info.node_name:
        return UNNAMED
    return f"{info.node_namespace.rstrip('/')}/{info.node_name}"


def describe_publishers(infos_by_topic: Mapping[str, Sequence[Any]], own: int = 0) -> list[str]:
    """One line per topic with more than ``own`` publishers: how many and which nodes."""
    out = []
    for topic, infos in infos_by_topic.items():
        if len(infos) > own:
            names = sorted(node_name(i) for i in infos)
            out.append(f"{topic} has {len(infos)} publisher(s) ({', '.join(names)})")
    return out


def wait_alone(spin_once: Callable[[], None], others: Callable[[], list[str]], heard: Iterable[str],
               discovery_wait: float, stop: Any = None, warn: Callable[[str], None] = print,
               clock: Callable[[], float] = time.monotonic) -> None:
    """Return once no other bridge is on the graph; raise :class:`OtherBridge` if one is.

    ``spin_once`` runs the node's callbacks for a moment (its subscriptions append the topic of
    each arrival to ``heard``); ``others`` lists the other publishers of :data:`BRIDGE_TOPICS`
    (:func:`describe_publishers`); ``stop`` (anything with ``is_set()``, set by a signal) ends the
    wait with :class:`StartInterrupted`; ``warn`` is told once when a silent publisher is waited for.
    A publisher listed without its node's name is given :data:`NAME_WAIT` s more to be named
    before the refusal or the warning names it.
    """
    start = clock()
    said = False
    while True:
        spin_once()
        if stop is not None and stop.is_set():
            raise StartInterrupted("interrupted while checking for another bridge")
        seen = others()
        waited = clock() - start
        arrivals = list(heard)
        if waited < discovery_wait:
            continue
        if any(UNNAMED in line for line in seen) and waited < discovery_wait + NAME_WAIT:
            continue  # discovery has the endpoint, not yet its node: the refusal would not say who
        if arrivals:
            who = "; ".join(seen) or "its publisher has left the graph since"
            raise OtherBridge(
                f"another bridge is running: a message arrived on {arrivals[0]} ({who}); "
                "refusing to start (two bridges would both apply commands): stop it first")
        if not seen:
            return
        if waited > discovery_wait + SILENT_PEER_WAIT:
            raise OtherBridge(
                f"another bridge is on the graph: {'; '.join(seen)}, silent for {waited:.0f} s; "
                "refusing to start (two bridges would both apply commands): stop it first")
        if not said:
            said = True
            warn(f"{'; '.join(seen)} but nothing is published: waiting up to {SILENT_PEER_WAIT:g} s "
                 "for it to leave the graph (a bridge killed moments ago stays until its DDS "
                 "lease ends)")
