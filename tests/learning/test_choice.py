"""One model choice per percept and role: the size principle, prequential scoring, the
paper's mode unchanged."""

import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from learning import ConceptLibrary, GoalLearner, coverage, learning_curve
from learning.choice import (
    GENERAL,
    ChoiceSets,
    Universe,
    canonical,
    fixed_score,
    log_density,
    new_model_score,
    orderings,
    prefix_boxes,
)
from learning.model import PerceptModel
from learning.synthetic import make_demonstrations
from perception.percepts import PerceptSet, PerceptSpec
from perception.state import Belief, WorldState

EPS = 0.008
PERCEPTS = PerceptSet([PerceptSpec("width", 1, EPS)])
# Three kinds of object, as their widths (m): what the library has seen, and a concept of each.
KINDS = {"marker": 0.021, "teabag": 0.075, "book": 0.098}
UNSEEN_KIND = 0.042  # a pill bottle: no concept holds it
RHO = 0.01  # the learner's default outlier share
# A new model's scoring as the learner does it by default (c = 2.5, the noise floor EPS).
NEW_MODEL = dict(c=2.5, sigma_floor=EPS / 2.5, outlier_share=RHO, criterion="prequential", count=12, seed=0)


@pytest.fixture(scope="module")
def library() -> ConceptLibrary:
    lib = ConceptLibrary(PERCEPTS)
    widths = [w for w in KINDS.values() for _ in range(20)] + [UNSEEN_KIND] * 5
    lib.observe([WorldState(tuple(Belief(f"b{i}", {"width": [w]}) for i, w in enumerate(widths)))])
    for kind, w in KINDS.items():
        model = PerceptModel.for_percept(EPS).fit(np.full((20, 1), w))
        lib.add("width", model, task=kind, role="criterion", n_demonstrations=20, label=kind)
    return lib


def _choose(library: ConceptLibrary, values, **params):
    learner = GoalLearner(percepts=PERCEPTS, library=library, **params)
    learner._validate_params()
    learner._prepare()
    return learner._choose("width", np.asarray(values, dtype=float).reshape(-1, 1), library.candidates("width"))


def test_a_concepts_share_of_what_was_seen_and_its_score_hand_computed(library):
    X = np.array([[0.075], [0.076], [0.021]])
    universe = Universe.of(library.reference["width"], X)
    # What was seen: the library's 65 widths and the task's 3.
    assert len(universe.points) == 68
    teabag = library.candidates("width")[1].model
    assert teabag.tau_ == pytest.approx([EPS])  # identical widths: the noise floor
    # It holds the 20 tea bags seen and two of the three values.
    share = 22 / 68
    assert universe.model_log_share(teabag) == pytest.approx(math.log(share))
    # Inside: (1 - rho) / |h| + rho; outside: rho.
    expected = 2 * math.log((1 - RHO) / share + RHO) + math.log(RHO)
    assert fixed_score(teabag, X, universe, RHO) == pytest.approx(expected)
    assert log_density([True, False], [0.0, 0.0], RHO) == pytest.approx([0.0, math.log(RHO)])
    # "Any width" holds everything seen: |h| = 1, a value earns log 1 = 0.
    general = library.general("width").model
    assert universe.model_log_share(general) == 0.0


def test_a_region_sized_by_each_demonstrations_choices_hand_computed(library):
    # Two tea bags moved (widths in canonical order). In the first scene nothing else could
    # have been chosen; in the second a marker could have, and was not.
    X = np.array([[0.075], [0.076]])
    alone = ChoiceSets.of([np.array([[0.075]]), np.array([[0.076]])])
    beside = ChoiceSets.of([np.array([[0.075]]), np.array([[0.076], [0.021]])])
    teabag = library.candidates("width")[1].model
    assert beside.model_log_share(teabag) == pytest.approx([0.0, math.log(0.5)])

    def scores(sets):
        learner = GoalLearner(percepts=PERCEPTS, library=library)
        learner._validate_params()
        learner._prepare()
        rows = learner._choose("width", X, library.candidates("width"), choice_sets=sets)
        return rows, {s.name: s.log_score for s, _ in rows}

    # Each value inside the tea bag's region is its scene's only choice: |h|_k = 1, log 1 = 0
    # per value, as "any width" earns. No evidence for the region: "any" is kept.
    rows, alone_scores = scores(alone)
    assert alone_scores["teabag"] == pytest.approx(0.0, abs=1e-12) and rows[0][0].kind == GENERAL
    # The marker passed over halves the region's share in the second scene:
    # log((1 - rho) / (1/2) + rho) = log 1.99.
    rows, beside_scores = scores(beside)
    assert rows[0][0].name == "teabag"
    assert beside_scores["teabag"] == pytest.approx(math.log(2 * (1 - RHO) + RHO))
    assert beside_scores["marker"] == pytest.approx(2 * math.log(RHO))
    # A new model: the first value from the universe (0), the second from the box of the
    # first, measured by the second's scene: 1.99 when the second is 0.076 (its scene holds
    # the marker), 1 when it is 0.075; the mean of the two orderings.
    assert beside_scores["new model"] == pytest.approx(0.5 * math.log(2 * (1 - RHO) + RHO))
    # Bounded per demonstration (a concept that held every choice of each scene): each
    # prediction counts as of a region holding all the choices, log 1 = 0.
    assert new_model_score(X, beside, share_floor=np.zeros(2), **NEW_MODEL) == pytest.approx(0.0, abs=1e-12)
    assert new_model_score(X, beside, share_floor=np.array([-np.inf, -np.inf]), **NEW_MODEL) == pytest.approx(
        beside_scores["new model"])
    with pytest.raises(ValueError, match="a choice in every row"):
        ChoiceSets(np.zeros((2, 1, 1)), np.array([[True], [False]]))


def test_identical_values_of_an_unseen_kind_favour_a_new_concept_over_any_from_two_on(library):
    # One value: nothing tells a new model from "any" (every fitted model predicts its
    # first value from the universe, log 0): the tie goes to what the library holds.
    ranked = _choose(library, [UNSEEN_KIND])
    assert [s.kind for s, _ in ranked[:2]] == ["general", "new"]
    assert ranked[0][0].log_score == pytest.approx(0.0, abs=1e-12) and ranked[1][0].log_score == 0.0
    for n in (2, 3, 5):
        assert _choose(library, [UNSEEN_KIND] * n)[0][0].kind == "new", n
    # From two on the new model wins on evidence, not on the tie: the second value falls in
    # the box of the first (the noise floor), hand-computed.
    universe = Universe.of(library.reference["width"], np.full((2, 1), UNSEEN_KIND))
    # The box of the first value (the noise floor) holds the 5 pill bottles seen and the 2
    # values, 7 of 67; but a new concept counts as no more specific than the most specific
    # concept of the percept in the library: each kind's holds its 20 of the 67.
    share, floor = 7 / 67, 20 / 67
    assert new_model_score(np.full((2, 1), UNSEEN_KIND), universe, **NEW_MODEL) == pytest.approx(
        math.log((1 - RHO) / share + RHO))
    two = new_model_score(np.full((2, 1), UNSEEN_KIND), universe, share_floor=math.log(floor), **NEW_MODEL)
    assert two == pytest.approx(math.log((1 - RHO) / floor + RHO))
    ranked = _choose(library, [UNSEEN_KIND] * 2)
    assert ranked[0][0].log_score == pytest.approx(two) and two > 1.0
    assert ranked[0][0].posterior > 0.5
    # The posterior is normalised over every candidate, concepts, extensions, "any", new.
    assert sum(s.posterior for s, _ in ranked) == pytest.approx(1.0)
    assert {s.kind for s, _ in ranked} == {"concept", "extension", "general", "new"}


def test_close_values_inside_a_concept_do_not_make_a_new_concept_more_specific_than_the_librarys():
    # The library knows one concept of the width, "wide" (2-10 cm), which holds 80 of the 100
    # widths seen, spread evenly over it. Two values 1 mm apart inside it (two teachers who
    # put the same kind of object down at one spot): the box of the first (the noise floor,
    # +-8 mm) holds 18 of the 102 seen and so predicts the second 4.5 times better than
    # "wide" does. Counted as no more specific than "wide", the new model predicts it as
    # "wide" does, and the first from the universe: "wide" explains both and is chosen.
    lib = ConceptLibrary(PERCEPTS)
    widths = list(np.linspace(0.0, 0.0195, 20)) + list(np.linspace(0.0205, 0.0995, 80))
    lib.observe([WorldState(tuple(Belief(f"b{i}", {"width": [w]}) for i, w in enumerate(widths)))])
    wide = PerceptModel(c=1.0, sigma_floor=0.04).fit(np.array([[0.06]]))
    lib.add("width", wide, task="T0", role="criterion", n_demonstrations=20, label="wide")
    X = np.array([[0.0800], [0.0810]])
    universe = Universe.of(lib.reference["width"], X)
    assert universe.model_log_share(wide) == pytest.approx(math.log(82 / 102))
    ranked = _choose(lib, X)
    scores = {s.name: s.log_score for s, _ in ranked}
    assert scores["wide"] == pytest.approx(2 * math.log((1 - RHO) / (82 / 102) + RHO))
    assert scores["new model"] == pytest.approx(math.log((1 - RHO) / (82 / 102) + RHO))
    assert ranked[0][0].name == "wide"
    unfloored = new_model_score(X, universe, **NEW_MODEL)
    assert unfloored == pytest.approx(math.log((1 - RHO) / (18 / 102) + RHO)) and unfloored > scores["wide"]


def test_an_expectation_is_sized_by_the_start_states_a_criterion_by_everything_seen():
    # 20 objects as the scenes were drawn, evenly 0.25-9.75 cm wide: 4 of them are "far"
    # (8-10 cm). The demonstrations put 10 of them there (the end states: 10 at 9 cm, 10
    # at 1 cm), so of the 40 values seen 14 are far. As an expectation, "far" is the share
    # of where the objects lay before anyone moved them, 4 of 20, and the task's 2 values:
    # 6 / 22. As a criterion, its share of everything seen, 16 / 42.
    lib = ConceptLibrary(PERCEPTS)
    state = lambda widths: WorldState(tuple(Belief(f"b{i}", {"width": [w]}) for i, w in enumerate(widths)))
    lib.observe([state(np.linspace(0.0025, 0.0975, 20))], [state([0.09] * 10 + [0.01] * 10)])
    far = lib.add("width", PerceptModel(c=1.0, sigma_floor=0.01).fit(np.array([[0.09]])), task="T0",
                  role="expectation", n_demonstrations=10, label="far")
    X, before = np.array([[0.09], [0.091]]), np.array([[0.02], [0.03]])
    learner = GoalLearner(percepts=PERCEPTS, library=lib)
    learner._validate_params()
    learner._prepare()
    learner._scored, learner._frame_choices = {}, []

    def far_score(role, before):
        selection = learner._choose_role(role, {"width": (X, before)})["width"][1]
        return next(c for c in selection.candidates if c.concept_id == far.id)

    as_expectation = far_score("expectation", before)
    assert as_expectation.log_share == pytest.approx(math.log(6 / 22))
    # Each value predicted with density (1 - rho) / |h| + rho; neither start lay far.
    assert as_expectation.log_score == pytest.approx(2 * math.log((1 - RHO) / (6 / 22) + RHO) + 2 * math.log1p(-RHO))
    assert far_score("criterion", None).log_share == pytest.approx(math.log(16 / 42))


def test_examples_from_answers_grow_the_fitted_candidates_which_pay_for_each_answer_they_grew_for(library):
    # Two tea bags demonstrated, then two answers: tea bags 8.6 and 8.5 cm wide, beyond the
    # concept's 7.5 +- 0.8 cm (a kind the library knew narrower than this task's).
    learner = GoalLearner(percepts=PERCEPTS, library=library)
    learner._validate_params()
    learner._prepare()
    X = np.array([[0.075], [0.076]])
    Y = np.array([[0.086], [0.085]])
    plain = {s.name: (s, m) for s, m in learner._choose("width", X, library.candidates("width"))}
    grown = {s.name: (s, m) for s, m in learner._choose("width", X, library.candidates("width"), given=Y)}
    surprise = math.log(RHO) - math.log1p(-RHO)
    # The concept is a fixed region: its score is the demonstrations', whatever was answered
    # (that it misses both answers is for the questions to weigh).
    assert grown["teabag"][0].log_score == pytest.approx(plain["teabag"][0].log_score)
    assert not grown["teabag"][1].membership(Y).any()
    # Its extension, which the demonstrations alone did not call for, now holds every example;
    # it predicted the demonstrations as the concept did, and had to grow for the first
    # answer (beyond 8.3 cm) but not for the second (inside the box grown to 8.6 + 0.8 cm).
    assert "teabag, extended" not in plain
    ext, region = grown["teabag, extended"]
    assert region.membership(np.vstack([X, Y])).all()
    assert ext.log_score == pytest.approx(plain["teabag"][0].log_score + surprise)
    # The new model is refitted to the demonstrations and the answers, and pays for the one
    # answer its box of the two demonstrations did not hold.
    new, model = grown["new model"]
    assert model.membership(np.vstack([X, Y])).all()
    assert new.log_score == pytest.approx(plain["new model"][0].log_score + surprise)
    # In the other order, the 8.5 cm answer is beyond the box of the demonstrations too, and
    # the 8.6 cm one inside the box grown to it: the same one growth.
    again = {s.name: s for s, _ in learner._choose("width", X, library.candidates("width"), given=Y[::-1])}
    assert again["teabag, extended"].log_score == pytest.approx(ext.log_score)


def test_values_of_one_grounded_kind_choose_its_concept(library):
    ranked = _choose(library, [0.075, 0.0752, 0.0749])
    assert (ranked[0][0].kind, ranked[0][0].name) == ("concept", "teabag")


def test_values_spread_over_three_grounded_concepts_favour_any(library):
    values = [KINDS["marker"], KINDS["teabag"], KINDS["book"], KINDS["teabag"], KINDS["marker"], KINDS["book"]]
    ranked = _choose(library, values)
    best = ranked[0][0]
    assert best.kind == "general" and best.concept_id == "any:width"
    # Each kind's concept misses two thirds of the values; the new model's prequential
    # predictions miss every new kind it meets.
    scores = {s.name: s.log_score for s, _ in ranked}
    assert scores["new model"] < 0.0 and scores["teabag"] < scores["new model"]


def test_a_noisy_value_does_not_rule_a_concept_out(library):
    # Nine teabags and one value off by a perception error: "teabag" still wins.
    values = [KINDS["teabag"]] * 9 + [0.05]
    assert _choose(library, values)[0][0].name == "teabag"


def test_canonical_order_and_orderings_are_deterministic():
    X = np.array([[0.3, 1.0], [0.1, 2.0], [0.1, 1.0]])
    assert canonical(X).tolist() == [[0.1, 1.0], [0.1, 2.0], [0.3, 1.0]]
    assert orderings(3, count=5, seed=0).shape == (6, 3)  # all 3! for small n
    big = orderings(7, count=5, seed=0)
    assert big.shape == (5, 7) and np.array_equal(big, orderings(7, count=5, seed=0))
    assert not np.array_equal(big, orderings(7, count=5, seed=1))


values_st = st.lists(
    st.one_of(st.sampled_from([KINDS["teabag"], KINDS["marker"], UNSEEN_KIND, KINDS["book"]]),
              st.floats(0.015, 0.105)),
    min_size=1, max_size=8,
)


@settings(max_examples=40, deadline=None)
@given(values=values_st, seed=st.integers(0, 2**16))
def test_the_choice_does_not_depend_on_the_order_of_the_demonstrations(library, values, seed):
    shuffled = list(np.random.default_rng(seed).permutation(values))
    first, second = _choose(library, values), _choose(library, shuffled)
    assert [(s.kind, s.concept_id, s.extends) for s, _ in first] == [(s.kind, s.concept_id, s.extends) for s, _ in second]
    assert [s.log_score for s, _ in first] == [s.log_score for s, _ in second]


@settings(max_examples=40, deadline=None)
@given(values=values_st, where=st.floats(-0.9, 0.9))
def test_adding_a_value_inside_the_chosen_model_never_switches_to_a_broader_one(library, values, where):
    best, model = _choose(library, values)[0]
    # A value inside the chosen region: along its axis, `where` of the way to its edge.
    inside = model.mean_ + where * model.tau_[0] * model.components_[0]
    assert model.membership(inside) == 1
    after, _ = _choose(library, values + [float(inside[0])])[0]
    assert round(after.log_share, 9) <= round(best.log_share, 9) or (after.kind, after.concept_id) == (best.kind, best.concept_id)


def test_parameters_are_validated(library):
    X = [[0.05]]
    for kwargs, message in (
        ({"criterion": "bayes"}, r"criterion='bayes' must be one of \('prequential', 'occam'\)"),
        ({"outlier_share": 1.0}, r"outlier_share=1.0 must be a finite number in \(0, 1.0\)"),
        ({"orderings": 0}, "orderings=0 must be an integer >= 1"),
        ({"paper": "yes"}, "paper='yes' must be True or False"),
        ({"criterion": "occam", "choice_sets": True}, "criterion='occam' cannot use them: pass criterion='prequential'"),
    ):
        with pytest.raises(ValueError, match=message):
            _choose(library, X, **kwargs)
    sets = ChoiceSets.of([np.array([[0.05], [0.075]])])
    with pytest.raises(TypeError, match="criterion 'occam' sizes a region on one Universe, got ChoiceSets"):
        new_model_score(np.array([[0.05]]), sets, **{**NEW_MODEL, "criterion": "occam"})


def test_the_paper_mode_learns_exactly_as_the_paper_did_on_the_paper_tasks():
    # Recorded from the learner before this change, with its beyond-the-paper rules off
    # (general concepts, extensions and the informativeness rule): eq. 5 on the synthetic T1-T5.
    # The paper grounded every continuous term of the first tasks, a place in both frames.
    golden = json.loads((Path(__file__).parent / "data" / "paper_mode_synthetic.json").read_text())
    library = ConceptLibrary()
    for task, seed in (("T1", 1), ("T2", 2)):
        GoalLearner(paper=True).fit(make_demonstrations(task, seed=seed)).ground(library)
    for task in ("T3", "T4", "T5"):
        data = make_demonstrations(task, seed=10)
        fitted = GoalLearner(library=library, paper=True).fit(data)
        assert coverage(fitted.goal_, data) == golden[task]["coverage"], task
        assert [[s.role, s.percept, s.chosen] for s in fitted.selections_] == golden[task]["chosen"], task
        posterior = [round(s.candidates[0].posterior, 6) if s.candidates else None for s in fitted.selections_]
        assert posterior == golden[task]["posterior"], task
        assert all(s.kind in ("concept", "new") for s in fitted.selections_)
    curve = learning_curve(make_demonstrations("T5", seed=4), library=library, orderings=3,
                           learner=GoalLearner(paper=True))
    assert [round(v, 6) for v in curve.coverage.tolist()] == golden["curve"]


@pytest.mark.parametrize("grounded", [True, False])
def test_any_ordering_of_the_same_demonstrations_learns_the_identical_goal(grounded):
    # Exactly, to the last bit: the teach-then-execute experiment runs one execution per
    # distinct goal, and n = all of every ordering must be one goal.
    library = ConceptLibrary()
    for task, seed in (("T1", 1), ("T2", 2)):
        GoalLearner().fit(make_demonstrations(task, seed=seed)).ground(library)
    data = list(make_demonstrations("T5", seed=10))
    terms = []
    for order in (range(len(data)), reversed(range(len(data))), np.random.default_rng(3).permutation(len(data))):
        goal = GoalLearner(library=library if grounded else None).fit([data[i] for i in order]).goal_.to_json()
        terms.append(json.dumps([goal["criteria"], goal["expectations"]], sort_keys=True))
    assert terms[0] == terms[1] == terms[2]


@settings(max_examples=40, deadline=None)
@given(values=st.lists(st.tuples(st.floats(-1, 1), st.floats(-1, 1)), min_size=2, max_size=6),
       axes=st.sampled_from(["pca", "frame"]))
def test_the_prequential_boxes_are_the_models_of_the_values_before_each(values, axes):
    X = np.asarray(values)
    mean, vectors, tau = prefix_boxes(X[None], c=2.5, sigma_floor=0.004, axes=axes)
    for k in range(1, len(X)):
        model = PerceptModel(sigma_floor=0.004, axes=axes).fit(X[:k])
        assert mean[0, k - 1] == pytest.approx(model.mean_, abs=1e-9)
        # The same box: each axis (up to sign) with its half-width.
        M = np.abs(vectors[0, k - 1].T @ model.components_.T)
        order = np.argmax(M, axis=1)
        assert tau[0, k - 1] == pytest.approx(model.tau_[order], abs=1e-6)
        if axes == "frame":
            assert np.array_equal(vectors[0, k - 1], np.eye(2))
