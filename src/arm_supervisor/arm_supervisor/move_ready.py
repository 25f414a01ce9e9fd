"""Whether the graph is ready for ``move`` (without ROS): what it still lacks, named.

The shell (:mod:`arm_supervisor.move_node`) reads counts and names off the graph into a
:class:`GraphView`; :func:`missing` lists what is not there yet: the bridge's samples, status and
services, the model nodes' publishers, the matched subscribers of ``/arm/reference`` and, when the
run is recorded, the recorder's subscriptions and its own report that it has matched every
publisher ``move`` depends on (``recorder/status``, arm_description.interfaces.RECORDER_STATUS).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

from arm_description.interfaces import JOINT_STATES, MODEL_TOPICS, REFERENCE, STATUS, resolve

from .move_config import MoveConfig


@dataclass
class GraphView:
    """What the shell reads off the graph for :func:`missing` (counts and names only)."""

    joint_state_publishers: int = 0
    reference_subscribers: int = 0
    model_publishers: dict[str, int] = field(default_factory=dict)
    #: topic -> node names subscribed to it (only asked for with ``wait_for_recorder``)
    subscribers: dict[str, set[str]] = field(default_factory=dict)
    node_names: set[str] = field(default_factory=set)
    namespace: str = "/"  # the node's: the names in the messages are resolved in it
    #: topic -> its publishers as we see them (only asked for with ``wait_for_recorder``)
    publishers: dict[str, int] = field(default_factory=dict)
    #: the recorder's report (resolved topic -> publishers its subscription matched); None: none yet
    recorder_matched: dict[str, int] | None = None


def missing(cfg: MoveConfig, view: GraphView, have_sample: bool, control: str | None,
            services_missing: Sequence[str]) -> list[str]:
    """List what the graph still lacks before the move may start (empty when ready)."""
    def r(name: str) -> str:
        return resolve(name, view.namespace)

    out = []
    if view.joint_state_publishers < 1:
        out.append(f"a publisher of {r(JOINT_STATES)} (daq_bridge)")
    elif not have_sample:
        out.append(f"a message on {r(JOINT_STATES)}")
    if control is None:
        out.append(f"an {r(STATUS)} message of the bridge (its control mode)")
    out += list(services_missing)
    for m in cfg.models:
        if view.model_publishers.get(m, 0) < 1:
            out.append(f"a publisher of {r(MODEL_TOPICS[m])} ({m}_feedforward)")
    # open_loop: the bridge applies a model's input alone and does not subscribe to the references;
    # it must have subscribed to a model's output instead (its own subscriptions follow its control)
    bridge = 0 if control == "open_loop" else 1
    want = bridge + len(cfg.models) + (1 if cfg.wait_for_recorder else 0)
    have = view.reference_subscribers
    if have < want:
        out.append(f"{want} matched subscribers of {r(REFERENCE)} ({'daq_bridge, ' if bridge else ''}"
                   f"{len(cfg.models)} model node(s){', recorder' if cfg.wait_for_recorder else ''}), "
                   f"have {have}")
    if control == "open_loop" and cfg.models and not any(
            view.subscribers.get(MODEL_TOPICS[m], set()) - {"recorder"} for m in cfg.models):
        out.append(f"the bridge's subscription of {' or '.join(r(MODEL_TOPICS[m]) for m in cfg.models)} "
                   "(control open_loop applies a model's input)")
    if cfg.wait_for_recorder:
        # the recorder's subscriptions to every control topic must be in the graph, so that it
        # has had the same chance as we did to match the model nodes' publishers
        for topic in recorder_topics(cfg):
            if "recorder" not in view.subscribers.get(topic, set()):
                out.append(f"the recorder's subscription of {r(topic)}")
        # ... and it must have matched them itself (pairwise discovery: seeing the recorder's
        # subscription does not mean the recorder has seen the publisher; a lockstep run is over in
        # about a second, before a late match would catch up, and the bag would lack the topic)
        if view.recorder_matched is None:
            out.append("the recorder's report on its subscriptions")
        else:
            for topic in recorder_topics(cfg):
                want, have = view.publishers.get(topic, 1), view.recorder_matched.get(r(topic), 0)
                if have < max(1, want):
                    out.append(f"the recorder matched to the publishers of {r(topic)} ({have} of {want})")
    if cfg.wait_for_nodes:
        out += [f"the node {name!r}" for name in cfg.wait_for_nodes if name not in view.node_names]
    return out


def recorder_topics(cfg: MoveConfig) -> tuple[str, ...]:
    """Return the topics whose recorder subscription :func:`missing` waits for."""
    return (JOINT_STATES, *(MODEL_TOPICS[m] for m in cfg.models))
