"""Check a finished bag, without ROS: that it stores what was written, and holds the whole run.

Two checks, one for each side of a recording:

* :func:`stored_problem` (the recorder, after closing its bag): the messages actually stored in the
  MCAP file (counted record by record from its chunks, CRCs checked) and the counts of
  ``metadata.yaml`` must equal what the recorder handed to the writer, per topic. A chunk lost
  inside the writer (e.g. an exception while it was being flushed) leaves the writer's own
  counters, and so the summary statistics it writes, unchanged: only reading the records back
  shows it.
* :func:`check_run` (the graph, after the run): the move's ``summary.json`` says which samples the
  supervisor answered (``origin_stamp_ns``, ``sample_time_s``, ``sample_ranges``: the run indices
  k, stamp t_k = origin + k T); the bag must hold an ``/arm/reference`` and a ``/joint_states``
  message with the stamp of each of them (the protocol of docs/DESIGN.md section 2: the supervisor
  answers ``/joint_states`` t_k with ``/arm/reference`` t_k). A recorder that stalled longer than
  the publishers' history (``control_qos`` depth) loses samples; this says how many and where:
  ``bag incomplete: N of M samples (...)``. A summary that names the model nodes the run depended
  on (``models``: ``fem``, ``dbm``) also needs each of their outputs (``/arm/fem/feedforward``,
  ``/arm/dbm/feedforward``, stamped with the reference they answer) for every one of those samples:
  a model node that fell behind and was stopped, or a recorder that lost its topic, leaves the
  comparison without them, and that is said the same way.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from arm_description.interfaces import JOINT_STATES, MODEL_TOPICS, REFERENCE, resolve, stamp_to_ns
from arm_description.yamlload import safe_yaml


class BagCheckError(ValueError):
    """The summary cannot be used for the check (the message says which key is wrong)."""


# ----------------------------------------------------------------------------- recorder side


def stored_counts(mcap_file: str | Path) -> dict[str, int]:
    """Messages per topic stored in one MCAP file, counted from its records (chunk CRCs checked).

    Read by armlab's one MCAP reader (:func:`arm_supervisor.bag.scan.scan_mcap`), record by
    record: not from the summary, which the writer's own counters fill. Raises ``ValueError``
    when the file cannot be read to its end (truncated, a damaged record or chunk).
    """
    from .bag.errors import BagError
    from .bag.scan import scan_mcap

    try:
        res = scan_mcap(mcap_file)
    except BagError as exc:
        raise ValueError(str(exc)) from None
    bad = [c.error for c in res.chunks if c.error]
    if res.problem or bad:
        raise ValueError(f"{mcap_file}: {res.problem or bad[0]}")
    counts: dict[int, int] = {}
    for cid, *_ in res.messages:
        counts[cid] = counts.get(cid, 0) + 1
    return {res.channels[cid].topic if cid in res.channels else f"<channel {cid}>": n
            for cid, n in counts.items()}


def metadata_counts(bag: str | Path) -> dict[str, int]:
    """Per-topic ``message_count`` of the bag's ``metadata.yaml`` (``ValueError`` if unreadable)."""
    import yaml

    path = Path(bag) / "metadata.yaml"
    try:
        doc = safe_yaml(path.read_text(encoding="utf-8"))
        info = doc["rosbag2_bagfile_information"]
        return {str(t["topic_metadata"]["name"]): int(t["message_count"])
                for t in info.get("topics_with_message_count") or []}
    except (OSError, yaml.YAMLError, KeyError, TypeError, ValueError, AttributeError) as exc:
        raise ValueError(f"{path}: cannot read the message counts ({type(exc).__name__}: {exc})") from None


def _diff(what: str, got: Mapping[str, int], want: Mapping[str, int]) -> str:
    bad = [f"{t} {got.get(t, 0)} of {n}" for t, n in sorted(want.items()) if got.get(t, 0) != n]
    bad += [f"{t} {n} not written" for t, n in sorted(got.items()) if t not in want and n]
    return f"{what}: {', '.join(bad)}" if bad else ""


def stored_problem(bag: str | Path, mcap_file: str | Path, written: Mapping[str, int]) -> str:
    """Compare what a closed bag stores with ``written`` (topic -> messages written); '' if equal.

    Otherwise one line: how many messages the file holds against how many were written, and which
    topics differ, in the file and in ``metadata.yaml``.
    """
    total = sum(written.values())
    try:
        stored = stored_counts(mcap_file)
    except (ValueError, OSError) as exc:
        return f"the bag cannot be read back ({exc}); {total} messages were written"
    problems = [_diff("stored", stored, written)]
    try:
        problems.append(_diff("metadata.yaml", metadata_counts(bag), written))
    except ValueError as exc:
        problems.append(str(exc))
    problems = [p for p in problems if p]
    if not problems:
        return ""
    n = sum(stored.values())
    return (f"the bag holds {n} messages but {total} were written ({total - n} lost): "
            + "; ".join(problems))


# ----------------------------------------------------------------------------- graph side


def index_ranges(indices: Iterable[int]) -> list[tuple[int, int]]:
    """Sorted distinct integers as inclusive runs: [0, 1, 2, 5, 6] -> [(0, 2), (5, 6)]."""
    out: list[tuple[int, int]] = []
    for i in sorted(set(int(v) for v in indices)):
        if out and i == out[-1][1] + 1:
            out[-1] = (out[-1][0], i)
        else:
            out.append((i, i))
    return out


def _expand(ranges: Iterable[Sequence[int]]) -> set[int]:
    out: set[int] = set()
    for r in ranges:
        out.update(range(int(r[0]), int(r[1]) + 1))
    return out


@dataclass(frozen=True)
class RunCheck:
    """What a run's bag holds of the samples the supervisor answered (see :func:`check_run`)."""

    expected: int  # samples the supervisor answered (M)
    present: int  # of them, with both /arm/reference and /joint_states in the bag (N)
    reference: int  # of them, with an /arm/reference in the bag
    joint_states: int  # of them, with a /joint_states in the bag
    move_expected: int  # answered samples inside the planned move's window
    move_present: int
    missing: tuple[tuple[int, int], ...] = ()  # run indices (inclusive ranges) missing from the bag
    sample_time: float = math.nan
    namespace: str = "/"  # the recorded arm's namespace (its topics: /NS/arm/reference ...)
    #: (model topic, answered samples, missing ranges) for each model the summary names
    models: tuple[tuple[str, int, tuple[tuple[int, int], ...]], ...] = ()

    @property
    def complete(self) -> bool:
        """Tell whether every answered sample is in the bag (with every named model's output)."""
        return self.present == self.expected and all(n == self.expected for _, n, _ in self.models)

    def problem(self) -> str:
        """``bag incomplete: N of M samples (...)``, or '' when complete."""
        if self.complete:
            return ""
        parts = []
        if self.present != self.expected:
            parts.append(self._samples_problem())
        for topic, n, missing in self.models:
            if n != self.expected:
                parts.append(f"bag incomplete: {resolve(topic, self.namespace)} answers {n} of "
                             f"{self.expected} samples; missing run samples {self._spans(missing)}: "
                             "the model node fell behind (or the recorder lost its topic)")
        return "; ".join(parts)

    def _spans(self, missing: Sequence[tuple[int, int]]) -> str:
        t = self.sample_time

        def span(a: int, b: int) -> str:
            idx = f"{a}" if a == b else f"{a}-{b}"
            if not math.isfinite(t):
                return idx
            return f"{idx} (t = {a * t:.2f} s)" if a == b else f"{idx} (t = {a * t:.2f}-{b * t:.2f} s)"

        shown = ", ".join(span(a, b) for a, b in missing[:5])
        return shown + (f" and {len(missing) - 5} more gaps" if len(missing) > 5 else "")

    def _samples_problem(self) -> str:
        where = f"; missing run samples {self._spans(self.missing)}" if self.missing else ""
        return (f"bag incomplete: {self.present} of {self.expected} samples "
                f"({resolve(REFERENCE, self.namespace)} {self.reference}, "
                f"{resolve(JOINT_STATES, self.namespace)} {self.joint_states} of {self.expected}"
                f"{where}; the planned move's window holds {self.move_present} of its "
                f"{self.move_expected}): the recorder lost data (stalled or starved?)")


def _int(summary: Mapping[str, Any], key: str) -> int:
    v = summary.get(key)
    if isinstance(v, bool) or not isinstance(v, int):
        raise BagCheckError(f"summary key {key!r}: expected an integer, got {v!r}")
    return v


def _ranges(summary: Mapping[str, Any], key: str) -> list[tuple[int, int]]:
    v = summary.get(key)
    if not isinstance(v, list):
        raise BagCheckError(f"summary key {key!r}: expected a list of [first, last] pairs, got {v!r}")
    out = []
    for r in v:
        if not (isinstance(r, list) and len(r) == 2 and all(isinstance(x, int) and not isinstance(x, bool)
                                                            for x in r) and r[0] <= r[1]):
            raise BagCheckError(f"summary key {key!r}: {r!r} is not a [first, last] pair of integers")
        out.append((r[0], r[1]))
    return out


def check_stamps(reference_ns: Iterable[int], joint_states_ns: Iterable[int],
                 summary: Mapping[str, Any], models: Mapping[str, Iterable[int]] | None = None) -> RunCheck:
    """Check the header stamps of a bag's ``/arm/reference`` and ``/joint_states`` against a summary.

    ``summary`` is the move's summary (``summary.json``): ``origin_stamp_ns`` (t_0),
    ``sample_time_s`` (T), ``sample_ranges`` (inclusive ranges of the run indices k the supervisor
    answered; t_k = t_0 + k T, mapped back as round((t - t_0) / T) like the supervisor's sequencer)
    and ``move_range`` (the indices of the planned move). ``models``: the stamps of each model
    topic the run depended on (every answered sample needs one). Raises :class:`BagCheckError`
    when a key is missing or malformed.
    """
    expected = _expand(_ranges(summary, "sample_ranges"))
    move = summary.get("move_range")
    move_range = _ranges({"move_range": [move]}, "move_range") if move is not None else []
    in_move = _expand(move_range) & expected
    if not expected:
        return RunCheck(0, 0, 0, 0, 0, 0)
    origin = _int(summary, "origin_stamp_ns")
    dt = summary.get("sample_time_s")
    if not isinstance(dt, (int, float)) or isinstance(dt, bool) or not math.isfinite(dt) or dt <= 0:
        raise BagCheckError(f"summary key 'sample_time_s': expected a number > 0, got {dt!r}")
    dt_ns = float(dt) * 1e9

    def indices(stamps: Iterable[int]) -> set[int]:
        return {round((int(s) - origin) / dt_ns) for s in stamps} & expected

    ref = indices(reference_ns)
    js = indices(joint_states_ns)
    both = ref & js
    answered = []
    for topic, stamps in (models or {}).items():
        got = indices(stamps)
        answered.append((topic, len(got), tuple(index_ranges(expected - got))))
    return RunCheck(expected=len(expected), present=len(both), reference=len(ref), joint_states=len(js),
                    move_expected=len(in_move), move_present=len(both & in_move),
                    missing=tuple(index_ranges(expected - both)), sample_time=float(dt),
                    models=tuple(answered))


def check_run(bag: str | Path, summary: Mapping[str, Any]) -> RunCheck:
    """Read the bag's ``/arm/reference`` and ``/joint_states`` stamps and :func:`check_stamps` them.

    With the model outputs of the models the summary names (``models``, as ``move`` writes it).
    Raises :class:`arm_supervisor.runio.RunError` for a bag that cannot be read and
    :class:`BagCheckError` for an unusable summary.
    """
    from .runio import read_topics

    models = summary.get("models", [])
    if not isinstance(models, list) or any(m not in MODEL_TOPICS for m in models):
        raise BagCheckError(f"summary key 'models': expected a list of {sorted(MODEL_TOPICS)}, "
                            f"got {models!r}")
    model_topics = [MODEL_TOPICS[m] for m in models]
    # in the bag's namespace (read_topics)
    msgs, meta = read_topics(bag, [REFERENCE, JOINT_STATES, *model_topics])

    def stamps(topic: str) -> list[int]:
        return [stamp_to_ns(m.header.stamp.sec, m.header.stamp.nanosec) for _, m in msgs.get(topic, [])]

    return replace(check_stamps(stamps(REFERENCE), stamps(JOINT_STATES), summary,
                                {t: stamps(t) for t in model_topics}),
                   namespace=str(meta["_namespace"]))
