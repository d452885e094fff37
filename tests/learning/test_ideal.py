"""The ideal observer (learning.ideal) on hand-computed cases."""

import math

import numpy as np
import pytest

from learning.ideal import (
    ANY,
    CHOICE,
    SIZE,
    Hypothesis,
    IdealObserver,
    SymbolicDemonstration,
    SymbolicObject,
    hypotheses,
)

RHO = 0.01


def _o(kind: str, place: str = "table_left", colour: str = "red", done: bool = False) -> SymbolicObject:
    return SymbolicObject(kind, colour, place, done)


def _score(observer: IdealObserver, h: Hypothesis) -> float:
    return float(observer.log_posterior_[observer.family_.index(h)])


def test_the_size_principle_hand_computed():
    # Seen: two markers, two books, all red, all on the left. One demonstration moved a marker.
    scene = (_o("marker"), _o("marker"), _o("book"), _o("book"))
    observer = IdealObserver(["marker", "book"], ["red"], likelihood=SIZE).fit([SymbolicDemonstration(scene, 0)])
    markers, anything = Hypothesis("marker", ANY, "anywhere"), Hypothesis(ANY, ANY, "anywhere")
    # |markers| = 1/2: log((1 - rho) / 0.5 + rho); "any" holds all: log 1.
    assert _score(observer, markers) == pytest.approx(math.log((1 - RHO) / 0.5 + RHO))
    assert _score(observer, anything) == pytest.approx(0.0)
    # "red" and "the left side" hold every object seen: no evidence, the broader is kept.
    assert observer.hypothesis_ == markers
    assert observer.posterior().sum() == pytest.approx(1.0)


def test_a_bonus_for_any_above_the_evidence_keeps_any():
    scene = (_o("marker"), _o("marker"), _o("book"), _o("book"))
    demo = [SymbolicDemonstration(scene, 0)]
    evidence = math.log((1 - RHO) / 0.5 + RHO)
    below = IdealObserver(["marker", "book"], ["red"], any_bonus=evidence - 0.01).fit(demo)
    above = IdealObserver(["marker", "book"], ["red"], any_bonus=evidence + 0.01).fit(demo)
    assert below.hypothesis_.kind == "marker" and above.hypothesis_.kind == ANY


def test_the_teachers_choice_hand_computed():
    # The scene holds a marker and a book not yet done, and a book already done; the marker
    # was moved. "markers": one choice; "anything": two (the done book is no choice).
    scene = (_o("marker"), _o("book"), _o("book", done=True))
    observer = IdealObserver(["marker", "book"], ["red"], likelihood=CHOICE).fit([SymbolicDemonstration(scene, 0)])
    markers, anything = Hypothesis("marker", ANY, "anywhere"), Hypothesis(ANY, ANY, "anywhere")
    assert _score(observer, markers) == pytest.approx(math.log((1 - RHO) / 1 + RHO / 2))
    assert _score(observer, anything) == pytest.approx(math.log((1 - RHO) / 2 + RHO / 2))
    assert observer.hypothesis_ == markers
    # A hypothesis that does not hold the moved object explains it as a slip only.
    assert _score(observer, Hypothesis("book", ANY, "anywhere")) == pytest.approx(math.log(RHO / 2))


def test_a_forced_choice_tells_nothing_under_the_teachers_choice():
    # The only object still to do is the one moved: every hypothesis that holds it explains
    # it alike, and the broadest is kept; the size principle reads the same scene as
    # evidence for whatever sets the marker apart from what was seen (its kind, or its side:
    # they hold the same objects, and the tie goes to the one with more "any").
    scene = (_o("marker"), _o("book", place="shelf", done=True), _o("book", place="table_right", done=True))
    demo = [SymbolicDemonstration(scene, 0)]
    choice = IdealObserver(["marker", "book"], ["red", "blue"], likelihood=CHOICE).fit(demo)
    assert choice.hypothesis_ == Hypothesis(ANY, ANY, "anywhere")
    size = IdealObserver(["marker", "book"], ["red", "blue"], likelihood=SIZE).fit(demo)
    assert size.hypothesis_ == Hypothesis(ANY, ANY, "table_left")
    assert size.log_posterior_.max() == pytest.approx(math.log((1 - RHO) * 3 + RHO))


def test_selects_what_the_chosen_hypothesis_holds_and_is_not_done():
    scene = (_o("marker"), _o("book"))
    observer = IdealObserver(["marker", "book"], ["red"], likelihood=CHOICE).fit([SymbolicDemonstration(scene, 0)])
    objects = [_o("marker"), _o("marker", done=True), _o("book"), _o("marker", place="shelf")]
    assert observer.selects(objects).tolist() == [True, False, False, True]


def test_the_family_and_its_validation():
    family = hypotheses(["b", "a", "a"], ["red"])
    # (any + 2 kinds) x (any + 1 colour) x 5 places.
    assert len(family) == 3 * 2 * 5 and family[0] == Hypothesis(ANY, ANY, "anywhere")
    with pytest.raises(ValueError, match="likelihood='weak'"):
        IdealObserver(["a"], ["red"], likelihood="weak").fit([SymbolicDemonstration((_o("a"),), 0)])
    with pytest.raises(ValueError, match="no demonstration"):
        IdealObserver(["a"], ["red"]).fit([])
    with pytest.raises(ValueError, match="already done"):
        SymbolicDemonstration((_o("a", done=True),), 0)
    with pytest.raises(ValueError, match="moved=3"):
        SymbolicDemonstration((_o("a"),), 3)
    with pytest.raises(ValueError, match="any_bonus=nan"):
        IdealObserver(["a"], ["red"], any_bonus=float("nan")).fit([SymbolicDemonstration((_o("a"),), 0)])
    assert np.isfinite(IdealObserver(["a"], ["red"]).fit([SymbolicDemonstration((_o("a"),), 0)]).log_posterior_).all()
