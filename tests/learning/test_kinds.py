"""One kind, one hypothesis (learning.kinds): the percepts a kind decides, chosen as one."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from learning import ConceptLibrary, GoalLearner
from learning.choice import CONCEPT, GENERAL
from learning.goal import CRITERION
from learning.model import PerceptModel
from perception.percepts import PerceptSet, PerceptSpec
from perception.state import Belief, WorldState

EPS = 0.008
PERCEPTS = PerceptSet([PerceptSpec("width", 1, EPS), PerceptSpec("height", 1, EPS)])
GROUP = (("width", "height"),)
# Three kinds as (width, height): a marker and a book are alike in height only.
KINDS = {"marker": (0.02, 0.02), "book": (0.10, 0.02), "teabag": (0.075, 0.06)}
RHO = 0.01


@pytest.fixture(scope="module")
def library() -> ConceptLibrary:
    # What was seen: 20 of each kind, every object with both percepts. One source task ("T1",
    # markers) grounded its kind: a width concept that holds markers only, and a height
    # concept that holds markers and books alike.
    lib = ConceptLibrary(PERCEPTS)
    objects = [v for v in KINDS.values() for _ in range(20)]
    lib.observe([WorldState(tuple(Belief(f"b{i}", {"width": [w], "height": [h]}) for i, (w, h) in enumerate(objects)))])
    for p, v in (("width", 0.02), ("height", 0.02)):
        lib.add(p, PerceptModel.for_percept(EPS).fit(np.full((20, 1), v)), task="T1", role=CRITERION,
                n_demonstrations=20, label=f"T1 {p}")
    return lib


def _chosen(library, objects, groups=GROUP):
    learner = GoalLearner(percepts=PERCEPTS, library=library, kind_groups=groups, frame_groups=())
    learner._validate_params()
    learner._prepare()
    learner._frame_choices, learner._kind_choices, learner._scored = [], [], {}
    X = np.array(objects, dtype=float)
    values = {"width": (X[:, :1], None), "height": (X[:, 1:], None)}
    out = learner._choose_role(CRITERION, values)
    return {p: out[p][0] for p in out}, {p: out[p][1] for p in out}, learner


def test_a_marker_and_a_book_are_no_kind_though_alike_in_height(library):
    objects = [KINDS["marker"], KINDS["book"]]
    # Each percept on its own: the height concept holds both, and wins by the size principle
    # (it holds 40 of the 62 values seen), so hC would reject every tea bag.
    alone, _, _ = _chosen(library, objects, groups=())
    assert alone["height"].concept_id is not None and alone["height"].label == "T1 height"
    assert alone["width"].concept_id == "any:width"
    # As one kind: T1's kind (both concepts) holds the marker, not the book.
    terms, selections, learner = _chosen(library, objects)
    assert terms["width"].concept_id == "any:width" and terms["height"].concept_id == "any:height"
    (choice,) = learner._kind_choices
    scores = {h.name: h.log_score for h in choice.hypotheses}
    # Seen: 60 objects and the 2 values. T1's kind holds the 20 markers and the marker value.
    share = 21 / 62
    assert scores["T1's kind"] == pytest.approx(math.log((1 - RHO) / share + RHO) + math.log(RHO))
    assert scores["any kind"] == pytest.approx(0.0, abs=1e-9)
    assert max(scores, key=scores.get) == "any kind"
    # Each percept's posterior is its marginal over the kinds: "any" first, normalised.
    for s in selections.values():
        assert s.candidates[0].kind == GENERAL
        assert sum(c.posterior for c in s.candidates) == pytest.approx(1.0)


def test_two_markers_are_the_source_tasks_kind(library):
    terms, selections, learner = _chosen(library, [KINDS["marker"], KINDS["marker"]])
    assert terms["width"].label == "T1 width" and terms["height"].label == "T1 height"
    scores = {h.name: h.log_score for h in learner._kind_choices[0].hypotheses}
    # 22 of 62 seen are markers (the 20 and the two values): each value earns log(0.99 / share + rho).
    assert scores["T1's kind"] == pytest.approx(2 * math.log((1 - RHO) / (22 / 62) + RHO))
    assert selections["width"].candidates[0].kind == CONCEPT


def test_two_tea_bags_no_source_moved_make_a_new_kind(library):
    terms, _, learner = _chosen(library, [KINDS["teabag"], KINDS["teabag"]])
    assert terms["width"].concept_id is None and terms["height"].concept_id is None
    best = max(learner._kind_choices[0].hypotheses, key=lambda h: h.log_score)
    assert best.name == "a new kind" and best.log_score > 0


@settings(max_examples=25, deadline=None)
@given(st.lists(st.sampled_from(sorted(KINDS)), min_size=1, max_size=6), st.randoms(use_true_random=False))
def test_the_kinds_choice_does_not_depend_on_the_order_of_the_objects(library, names, rnd):
    objects = [KINDS[n] for n in names]
    shuffled = list(objects)
    rnd.shuffle(shuffled)
    a, _, _ = _chosen(library, objects)
    b, _, _ = _chosen(library, shuffled)
    for p in a:
        assert a[p].concept_id == b[p].concept_id
        assert np.allclose(a[p].model.mean_, b[p].model.mean_) and np.allclose(a[p].model.tau_, b[p].model.tau_)


def test_a_percept_in_a_kind_group_and_a_frame_group_is_refused():
    with pytest.raises(ValueError, match="in a frame group and a kind group"):
        GoalLearner(percepts=PERCEPTS, kind_groups=GROUP, frame_groups=GROUP)._validate_params()
    with pytest.raises(ValueError, match="kind_groups=\\('width',\\)"):
        GoalLearner(percepts=PERCEPTS, kind_groups=("width",))._validate_params()
