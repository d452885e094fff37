"""Demonstration analysis: matching, change detection under noise, C and E, rejections."""

import numpy as np
import pytest

from learning.demonstration import analyse_demonstration
from perception.percepts import PerceptSet, PerceptSpec
from perception.state import Belief, Demonstration, WorldState

PERCEPTS = PerceptSet(
    [PerceptSpec("colour", 3, 0.1), PerceptSpec("size", 1, 0.01), PerceptSpec("location", 2, 0.02)]
)
RED, BLUE = [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]


def _belief(i, colour, size, location, **kw):
    return Belief(f"b{i}", {"colour": colour, "size": [size], "location": location}, **kw)


def _demo(start, end, **kw):
    return Demonstration(WorldState(tuple(start)), WorldState(tuple(end)), id="d", teacher="t", task="T", **kw)


def _scene(rng, noise):
    """Five objects; the third (a blue one) moves 30 cm; every value gets sensor noise."""
    objects = [(RED, 0.05, [0.3, 0.2]), (RED, 0.05, [0.5, 0.2]), (BLUE, 0.07, [0.4, -0.2]),
               (BLUE, 0.07, [0.6, -0.1]), (RED, 0.02, [0.35, 0.0])]

    def observe(objs, ids):
        return [
            _belief(k, np.add(c, rng.normal(0, noise * 0.1, 3)), s + rng.normal(0, noise * 0.01),
                    np.add(p, rng.normal(0, noise * 0.02, 2)))
            for k, (c, s, p) in zip(ids, objs)
        ]

    moved = list(objects)
    moved[2] = (BLUE, 0.07, [0.4, 0.1])
    # The end state lists beliefs in another order with other ids, as a tracker might.
    order = [4, 2, 0, 3, 1]
    return observe(objects, range(5)), observe([moved[k] for k in order], [10 + k for k in order])


@pytest.mark.parametrize("seed", range(10))
def test_the_moved_object_is_found_under_noise_below_threshold(seed):
    rng = np.random.default_rng(seed)
    start, end = _scene(rng, noise=0.3)  # noise std = 0.3 eps per component: ||dv|| often > eps
    a = analyse_demonstration(_demo(start, end), PERCEPTS)
    assert a.accepted, a.reason
    assert a.start_belief.id == "b2" and a.end_belief.id == "b12"
    assert a.changed == ("location",)
    assert set(a.criteria) == {"colour", "size", "location"}
    assert a.criteria["location"] == pytest.approx([0.4, -0.2], abs=0.03)
    assert set(a.expectations) == {"location"}
    assert a.expectations["location"] == pytest.approx([0.4, 0.1], abs=0.03)
    assert dict(a.matches)["b0"] == "b10" and dict(a.matches)["b3"] == "b13"


def test_look_alike_objects_stay_matched_to_themselves():
    # Two identical red cubes; the first moves past the second: the fewest-changes matching
    # explains it with one change, not two.
    start = [_belief(0, RED, 0.05, [0.3, 0.0]), _belief(1, RED, 0.05, [0.4, 0.0])]
    end = [_belief(0, RED, 0.05, [0.55, 0.0]), _belief(1, RED, 0.05, [0.4, 0.0])]
    a = analyse_demonstration(_demo(start, end), PERCEPTS)
    assert a.accepted
    assert a.start_belief.id == "b0" and a.end_belief.id == "b0"


def test_no_change_is_rejected_with_a_reason():
    rng = np.random.default_rng(0)
    start, _ = _scene(rng, 0.3)
    a = analyse_demonstration(_demo(start, start), PERCEPTS)
    assert not a.accepted and "no belief changed" in a.reason


def test_two_objects_moved_equally_is_ambiguous():
    start = [_belief(0, RED, 0.05, [0.3, 0.2]), _belief(1, BLUE, 0.07, [0.4, -0.2])]
    end = [_belief(0, RED, 0.05, [0.3, -0.1]), _belief(1, BLUE, 0.07, [0.4, 0.1])]
    a = analyse_demonstration(_demo(start, end), PERCEPTS)
    assert not a.accepted and "ambiguous" in a.reason


def test_a_small_knock_does_not_hide_the_demonstrated_move():
    start = [_belief(0, RED, 0.05, [0.3, 0.2]), _belief(1, BLUE, 0.07, [0.4, -0.2])]
    end = [_belief(0, RED, 0.05, [0.33, 0.2]), _belief(1, BLUE, 0.07, [0.4, 0.15])]
    a = analyse_demonstration(_demo(start, end), PERCEPTS)
    assert a.accepted and a.start_belief.id == "b1"
    assert a.change_scores["b0"] > 0  # the knocked object is noticed, not chosen


def test_belief_count_change_and_merged_blobs_are_rejected():
    start = [_belief(0, RED, 0.05, [0.3, 0.2]), _belief(1, BLUE, 0.07, [0.4, -0.2])]
    a = analyse_demonstration(_demo(start, start[:1]), PERCEPTS)
    assert not a.accepted and "2 beliefs and the end has 1" in a.reason
    end = [start[0], _belief(1, BLUE, 0.07, [0.4, 0.1], merged=True)]
    a = analyse_demonstration(_demo(start, end), PERCEPTS)
    assert not a.accepted and "merged" in a.reason
    a = analyse_demonstration(_demo([], []), PERCEPTS)
    assert not a.accepted and "no beliefs" in a.reason


def test_a_changed_appearance_is_an_expectation_too():
    start = [_belief(0, RED, 0.05, [0.3, 0.2]), _belief(1, BLUE, 0.07, [0.4, -0.2])]
    end = [_belief(0, RED, 0.05, [0.3, 0.2]), _belief(1, BLUE, 0.09, [0.4, 0.1])]  # grew and moved
    a = analyse_demonstration(_demo(start, end), PERCEPTS)
    assert a.accepted and a.changed == ("size", "location")
    assert a.expectations["size"] == pytest.approx([0.09])


def test_ambiguity_ratio_is_validated():
    with pytest.raises(ValueError, match="ambiguity_ratio=0"):
        analyse_demonstration(_demo([], []), PERCEPTS, ambiguity_ratio=0)
