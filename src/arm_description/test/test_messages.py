"""The shared message conventions (arm_description.messages): joint vectors and stamps."""

from __future__ import annotations

import math

import pytest

from arm_description.messages import MessageError, joint_vector

NAMES = ("slew", "shoulder", "elbow", "wrist")


def test_joint_vector_reorders_by_name() -> None:
    assert joint_vector(["wrist", "slew", "elbow", "shoulder"], [4, 1, 3, 2], "x") == (1, 2, 3, 4)
    assert joint_vector([], [1, 2, 3, 4], "x") == (1, 2, 3, 4)


@pytest.mark.parametrize(("names", "values", "match"), [
    (["slew", "shoulder", "elbow", "hand"], [1, 2, 3, 4], "missing"),
    (list(NAMES), [1, 2, 3], "4 names but 3 values"),
    (list(NAMES), [1, 2, math.nan, 4], r"non-finite.*'elbow'"),
    (list(NAMES), [1, 2, math.inf, 4], r"non-finite.*'elbow'"),
    (["slew", "slew", "elbow", "wrist"], [1, 2, 3, 4], "repeated"),
    ([], [1, 2, 3], "expected 4 values"),
    (list(NAMES), [1, "a", 3, 4], "must be numbers"),
])
def test_joint_vector_refusals_name_the_problem(names: list[str], values: list[object], match: str) -> None:
    with pytest.raises(MessageError, match=match):
        joint_vector(names, values, "what")  # type: ignore[arg-type]
