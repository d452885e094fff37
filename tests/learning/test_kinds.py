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
    learner._frame_choices, learner._criteria_joint, learner._scored = [], [], {}
    X = np.array(objects, dtype=float)
    values = {"width": (X[:, :1], None), "height": (X[:, 1:], None)}
    out = learner._choose_role(CRITERION, values)
    return {p: out[p][0] for p in out}, {p: out[p][1] for p in out}, learner


def _kinds(learner) -> dict[str, float]:
    # hC's joint hypotheses here are the kinds alone (the percept set has nothing else).
    return {combo[0].name: score for combo, score in learner._criteria_joint}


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
    scores = _kinds(learner)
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
    scores = _kinds(learner)
    # 22 of 62 seen are markers (the 20 and the two values): each value earns log(0.99 / share + rho).
    assert scores["T1's kind"] == pytest.approx(2 * math.log((1 - RHO) / (22 / 62) + RHO))
    assert selections["width"].candidates[0].kind == CONCEPT


def test_two_tea_bags_no_source_moved_make_a_new_kind(library):
    terms, _, learner = _chosen(library, [KINDS["teabag"], KINDS["teabag"]])
    assert terms["width"].concept_id is None and terms["height"].concept_id is None
    scores = _kinds(learner)
    assert max(scores, key=scores.get) == "a new kind" and scores["a new kind"] > 0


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


def test_a_colour_is_sized_among_the_objects_of_the_kind_hand_computed():
    # Seen: 10 green and 10 red tea bags, 20 green markers. One source task ("T2", green tea
    # bags) grounded its kind (width, height) and "green". After two green tea bags, "green"
    # holds 3/4 of everything seen but half of the tea bags: the joint weighs the colour by
    # the latter (learning.joint).
    percepts = PerceptSet([PerceptSpec("width", 1, EPS), PerceptSpec("height", 1, EPS), PerceptSpec("colour", 1, 0.05)])
    teabag, marker, green, red = (0.075, 0.06), (0.02, 0.02), 0.3, 0.9
    objects = [(*teabag, green)] * 10 + [(*teabag, red)] * 10 + [(*marker, green)] * 20
    lib = ConceptLibrary(percepts)
    lib.observe([WorldState(tuple(Belief(f"b{i}", {"width": [w], "height": [h], "colour": [c]})
                                  for i, (w, h, c) in enumerate(objects)))])
    for p, v, eps in (("width", teabag[0], EPS), ("height", teabag[1], EPS), ("colour", green, 0.05)):
        lib.add(p, PerceptModel.for_percept(eps).fit(np.full((10, 1), v)), task="T2", role=CRITERION,
                n_demonstrations=10, label=f"T2 {p}")
    learner = GoalLearner(percepts=percepts, library=lib, kind_groups=GROUP, frame_groups=())
    learner._validate_params()
    learner._prepare()
    learner._frame_choices, learner._criteria_joint, learner._scored = [], [], {}
    X = np.array([[*teabag, green]] * 2)
    out = learner._choose_role(CRITERION, {"width": (X[:, :1], None), "height": (X[:, 1:2], None),
                                           "colour": (X[:, 2:], None)})
    joints = {tuple(h.name for h in combo): score for combo, score in learner._criteria_joint}
    # 42 values seen (the 40 and the task's 2): the green tea bags are 12, the tea bags 22.
    assert joints[("T2's kind", "T2 colour")] == pytest.approx(2 * math.log((1 - RHO) * 42 / 12 + RHO))
    assert joints[("T2's kind", "any colour")] == pytest.approx(2 * math.log((1 - RHO) * 42 / 22 + RHO))
    # Each percept's posterior is its marginal over the joint, the chosen first.
    colour = out["colour"][1].candidates
    assert colour[0].name == "T2 colour"
    total = sum(math.exp(s) for s in joints.values())
    green_mass = sum(math.exp(s) for names, s in joints.items() if names[1] == "T2 colour")
    assert colour[0].posterior == pytest.approx(green_mass / total)
