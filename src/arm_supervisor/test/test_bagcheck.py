"""bagcheck on real MCAP bags: stored vs written counts, and a run's bag against the move's summary.

A chunk is really lost inside the writer; summaries come from the supervisor's own sequencer.
"""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Iterable
from pathlib import Path
from types import FrameType
from typing import Any

import pytest
from bag_samples import DT, SAMPLES, T0, cdr, write_bag
from rosbags.rosbag2 import Reader

from arm_description.params import load_arm
from arm_supervisor.bag.writer import BagWriter
from arm_supervisor.bagcheck import (
    BagCheckError,
    check_run,
    check_stamps,
    index_ranges,
    stored_counts,
    stored_problem,
)
from arm_supervisor.supervisor import MoveRequest, MoveSequencer, plan_move, summarise, write_summary

ARM = load_arm()


def interrupt_inside_chunk_flush(which: int) -> Any:
    """Return a tracer that raises KeyboardInterrupt inside the mcap writer's ``which``-th chunk flush.

    It fires on the first line executed after the chunk builder has been emptied into ``chunk_data``
    (before the chunk reaches the file): what an asynchronous KeyboardInterrupt from a signal handler
    does when it lands there (Python runs signal handlers between bytecodes, as it calls tracers).
    """
    state = {"calls": 0, "fired": False}

    def local(frame: FrameType, event: str, arg: Any) -> Any:
        if event == "line" and not state["fired"] and "chunk_data" in frame.f_locals:
            state["fired"] = True
            raise KeyboardInterrupt
        return local

    def tracer(frame: FrameType, event: str, arg: Any) -> Any:
        if event == "call" and frame.f_code.co_name == "__finalize_chunk":
            state["calls"] += 1
            if state["calls"] == which and not state["fired"]:
                return local
        return None

    return tracer, state


def _write(writer: BagWriter, topic: str, ks: Iterable[int]) -> None:
    for k in ks:
        writer.write(topic, T0 + k * DT, cdr(topic, k))


def test_a_good_bag_stores_what_was_written(tmp_path: Path) -> None:
    written = write_bag(tmp_path / "bag", {"/joint_states": 300, "/arm/reference": 120}, chunk_size=2000)
    assert stored_counts(tmp_path / "bag" / "bag_0.mcap") == {"/joint_states": 300, "/arm/reference": 120}
    assert stored_problem(tmp_path / "bag", tmp_path / "bag" / "bag_0.mcap",
                          {t: len(v) for t, v in written.items()}) == ""


def test_a_chunk_lost_inside_the_writer_is_found_by_reading_the_bag_back(tmp_path: Path) -> None:
    """The bug of issue 12 item 3: KeyboardInterrupt in the chunk flush, the writer closes 'fine'."""
    bag = tmp_path / "bag"
    w = BagWriter(bag)  # one chunk of 1 MB: the 100 messages below are all in the open chunk
    w.add_topic("/joint_states", SAMPLES["/joint_states"][0])
    _write(w, "/joint_states", range(100))
    tracer, state = interrupt_inside_chunk_flush(1)
    previous = sys.gettrace()  # coverage's tracer: put it back afterwards
    sys.settrace(tracer)
    try:
        with pytest.raises(KeyboardInterrupt):
            w.flush()  # the periodic flush the recorder's timer does
    finally:
        sys.settrace(previous)
    assert state["fired"]
    _write(w, "/joint_states", range(100, 150))
    w.close()  # closes without complaint: summary and metadata.yaml count 150
    with Reader(bag) as reader:  # independent reader: the file really lacks the first 100
        stamps = [t for _c, t, _d in reader.messages()]
        assert reader.message_count == 150  # ...while metadata.yaml claims all of them
    assert len(stamps) == 50
    problem = stored_problem(bag, bag / "bag_0.mcap", {"/joint_states": w.message_count})
    assert problem.startswith("the bag holds 50 messages but 150 were written (100 lost)")
    assert "stored: /joint_states 50 of 150" in problem


def test_metadata_that_disagrees_is_reported(tmp_path: Path) -> None:
    write_bag(tmp_path / "bag", {"/joint_states": 10})
    meta = tmp_path / "bag" / "metadata.yaml"
    meta.write_text(meta.read_text().replace("message_count: 10", "message_count: 9"))
    problem = stored_problem(tmp_path / "bag", tmp_path / "bag" / "bag_0.mcap", {"/joint_states": 10})
    assert "metadata.yaml: /joint_states 9 of 10" in problem


def test_unreadable_file_is_a_problem_not_a_traceback(tmp_path: Path) -> None:
    write_bag(tmp_path / "bag", {"/joint_states": 200})
    f = tmp_path / "bag" / "bag_0.mcap"
    f.write_bytes(f.read_bytes()[: f.stat().st_size // 2])
    problem = stored_problem(tmp_path / "bag", f, {"/joint_states": 200})
    assert problem.startswith("the bag cannot be read back") and "200 messages were written" in problem


def test_index_ranges() -> None:
    assert index_ranges([5, 0, 1, 2, 6, 2]) == [(0, 2), (5, 6)]
    assert index_ranges([]) == []


# ----------------------------------------------------------------------------- a run's bag


HOLD_START, HOLD_GOAL = 10, 50  # the graph's 0.4 s and 2 s at 40 ms


def paper_summary(seen: Iterable[int] | None = None) -> dict[str, Any]:
    """Return the summary of the paper's move as the supervisor writes it, having answered ``seen``."""
    seq = MoveSequencer(plan_move(MoveRequest(), ARM), ARM.sample_time, HOLD_START, HOLD_GOAL)
    for k in (range(seq.total) if seen is None else seen):
        seq.on_sample(T0 + k * DT, seq.point(k).positions)
    return summarise(seq, ARM, completed=seq.done).as_dict()


def run_bag(path: Path, reference: Iterable[int], joint_states: Iterable[int],
            models: dict[str, Iterable[int]] | None = None) -> Path:
    """Write a run bag with the recorder's writer: the given samples of each topic, stamps T0 + k DT."""
    with BagWriter(path) as w:
        topics = {"/joint_states": joint_states, "/arm/reference": reference,
                  **{f"/arm/{m}/feedforward": ks for m, ks in (models or {}).items()}}
        for topic, ks in topics.items():
            w.add_topic(topic, SAMPLES[topic][0])
            _write(w, topic, ks)
    return path


def test_summary_says_which_samples_the_bag_must_hold() -> None:
    s = paper_summary()
    assert s["samples_seen"] == 141 and s["origin_stamp_ns"] == T0
    assert s["sample_time_s"] == pytest.approx(0.04) and s["sample_ranges"] == [[0, 140]]
    assert s["move_range"] == [10, 90]
    skipped = paper_summary([k for k in range(141) if k not in (20, 21, 60)])
    assert skipped["sample_ranges"] == [[0, 19], [22, 59], [61, 140]] and skipped["samples_skipped"] == 3


def test_complete_bag_passes(tmp_path: Path) -> None:
    bag = run_bag(tmp_path / "bag", range(-3, 141), range(-5, 142))  # probe/pre samples and one after
    res = check_run(bag, paper_summary())
    assert res.complete and res.expected == res.present == 141 and res.move_present == 81
    assert res.problem() == ""


def test_a_stall_that_lost_42_samples_is_reported(tmp_path: Path) -> None:
    lost = range(40, 82)
    keep = [k for k in range(141) if k not in lost]
    bag = run_bag(tmp_path / "bag", keep, keep)
    res = check_run(bag, paper_summary())
    assert (res.expected, res.present, res.reference, res.joint_states) == (141, 99, 99, 99)
    assert res.missing == ((40, 81),)
    assert (res.move_expected, res.move_present) == (81, 81 - 42)
    text = res.problem()
    assert text.startswith("bag incomplete: 99 of 141 samples")
    assert "missing run samples 40-81 (t = 1.60-3.24 s)" in text
    assert "the planned move's window holds 39 of its 81" in text


def test_only_joint_states_missing_and_a_late_tail(tmp_path: Path) -> None:
    js = [k for k in range(141) if k != 7]
    bag = run_bag(tmp_path / "bag", range(130), js)  # the bag ends before the last 11 references
    res = check_run(bag, paper_summary())
    assert (res.present, res.reference, res.joint_states) == (129, 130, 140)
    assert res.missing == ((7, 7), (130, 140))
    assert res.move_present == 81  # 7 and 130-140 are hold samples, outside the move (10-90)
    assert "missing run samples 7 (t = 0.28 s), 130-140" in res.problem()


def test_samples_the_supervisor_skipped_are_not_expected(tmp_path: Path) -> None:
    seen = [k for k in range(141) if k not in (20, 21)]
    bag = run_bag(tmp_path / "bag", seen, range(141))
    res = check_run(bag, paper_summary(seen))
    assert res.complete and res.expected == 139


def test_the_model_outputs_of_the_models_the_summary_names_are_checked(tmp_path: Path) -> None:
    """A model node stopped with a backlog (or a topic the recorder lost) leaves the comparison short."""
    whole = range(-3, 141)
    good = run_bag(tmp_path / "good", whole, whole, {"fem": whole, "dbm": whole})
    summary = {**paper_summary(), "models": ["fem", "dbm"]}
    res = check_run(good, summary)
    answered = [(t, n) for t, n, _ in res.models]
    assert res.complete and answered == [("arm/fem/feedforward", 141), ("arm/dbm/feedforward", 141)]
    short = run_bag(tmp_path / "short", whole, whole, {"fem": range(110), "dbm": []})
    res = check_run(short, summary)
    assert not res.complete and res.present == 141  # the samples themselves are all there
    text = res.problem()
    assert "/arm/fem/feedforward answers 110 of 141 samples; missing run samples 110-140" in text
    assert "/arm/dbm/feedforward answers 0 of 141 samples; missing run samples 0-140" in text
    assert "the recorder lost data" not in text
    assert check_run(short, {**summary, "models": ["fem"]}).problem().count("bag incomplete") == 1
    assert check_run(short, paper_summary()).complete  # a summary naming no models: not checked
    with pytest.raises(BagCheckError, match="'models'"):
        check_run(good, {**summary, "models": ["servo"]})


def test_stamps_between_samples_map_like_the_sequencer() -> None:
    s = paper_summary()
    jitter = [T0 + k * DT + (DT // 3 if k % 2 else -DT // 3) for k in range(141)]
    assert check_stamps(jitter, jitter, s).complete


@pytest.mark.parametrize("key,value,text", [
    ("sample_ranges", None, "sample_ranges"), ("sample_ranges", [[3, 1]], "[3, 1]"),
    ("origin_stamp_ns", 1.5, "origin_stamp_ns"), ("sample_time_s", 0, "sample_time_s"),
    ("sample_time_s", float("nan"), "sample_time_s")])
def test_a_malformed_summary_is_named(key: str, value: Any, text: str) -> None:
    s = paper_summary()
    s[key] = value
    with pytest.raises(BagCheckError, match=text):
        check_stamps([], [], s)


def test_summary_json_is_strict_json(tmp_path: Path) -> None:
    """No NaN in summary.json: a run without samples writes null for its undefined figures."""
    seq = MoveSequencer(plan_move(MoveRequest(), ARM), ARM.sample_time, HOLD_START, HOLD_GOAL)
    s = summarise(seq, ARM, completed=False, failure="no data")
    path = write_summary(s, tmp_path / "summary.json", {"x": float("inf")})

    def refuse(name: str) -> None:
        raise ValueError(f"non-standard JSON constant {name}")

    data = json.loads(path.read_text(), parse_constant=refuse)
    assert data["goal_position_error_mm"] is None and data["x"] is None
    assert data["tracking_rms_deg"] == {"slew": None, "shoulder": None, "elbow": None, "wrist": None}
    assert data["final_position_m"] == [None, None, None]
    assert data["sample_ranges"] == [] and data["origin_stamp_ns"] is None
    assert math.isclose(data["sample_time_s"], 0.04)


def test_an_unwritable_summary_raises_oserror(tmp_path: Path) -> None:
    (tmp_path / "summary.json").mkdir()
    seq = MoveSequencer(plan_move(MoveRequest(), ARM), ARM.sample_time)
    with pytest.raises(OSError):
        write_summary(summarise(seq, ARM, completed=False), tmp_path / "summary.json")
