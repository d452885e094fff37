"""Goal learning with and without a concept library (eq. 5), grounding, and transfer."""

import dataclasses
import math

import numpy as np
import pytest

from learning import (
    ConceptLibrary,
    GoalLearner,
    NoUsableDemonstrationsError,
    TaskGoal,
    analyse_demonstration,
    coverage,
    learning_curve,
    learning_curves_by_teacher,
)
from learning.choice import CONCEPT, GENERAL
from learning.concepts import region_contains
from learning.learner import CandidateScore
from learning.model import PerceptModel
from learning.synthetic import make_demonstrations
from perception.percepts import PerceptSet, PerceptSpec
from perception.state import Belief, Demonstration, WorldState

# A three-task world in numbers only: coloured objects start in a band near the robot and
# are moved into one of two zones.
PERCEPTS = PerceptSet([PerceptSpec("colour", 3, 0.1), PerceptSpec("location", 2, 0.02)])
COLOURS = {"red": [1.0, 0.0, 0.0], "blue": [0.0, 0.0, 1.0], "green": [0.0, 1.0, 0.0]}
START_BAND = ([0.10, -0.40], [0.30, 0.40])
# Zones are elongated so their models' principal axes follow the zone's sides.
ZONES = {"Z1": ([0.50, 0.22], [0.62, 0.28]), "Z2": ([0.50, -0.28], [0.62, -0.22])}
TASKS = {"A": ("red", "Z1"), "B": ("blue", "Z2"), "C": ("red", "Z2")}


def _demos(task: str, n: int, seed: int, teacher: str = "t1") -> list[Demonstration]:
    colour, zone = TASKS[task]
    rng = np.random.default_rng(seed)
    noise = 0.05  # of eps: well inside the sensor noise floor
    demos = []
    for k in range(n):
        colours = [colour] + list(rng.choice(list(COLOURS), 3))
        spots = rng.uniform(*START_BAND, (4, 2))

        def observe(locations):
            return WorldState(tuple(
                Belief(f"b{i}", {"colour": np.add(COLOURS[c], rng.normal(0, noise * 0.1, 3)),
                                 "location": np.add(p, rng.normal(0, noise * 0.02, 2))})
                for i, (c, p) in enumerate(zip(colours, locations))
            ))

        start = observe(spots)
        moved = spots.copy()
        moved[0] = rng.uniform(*ZONES[zone])
        demos.append(Demonstration(start, observe(moved), teacher=teacher, task=task, id=f"{task}{k}"))
    return demos


@pytest.fixture(scope="module")
def library() -> ConceptLibrary:
    lib = ConceptLibrary(PERCEPTS)
    for seed, task in enumerate("AB"):
        GoalLearner(percepts=PERCEPTS).fit(_demos(task, 40, seed)).ground(lib)
    return lib


def test_grounding_makes_one_concept_per_continuous_model(library):
    # Per task the colour criterion and the location expectation; where the objects start
    # (anywhere in one band) is explained as well by "anywhere", and is not grounded.
    assert len(library) == 4
    assert {(c.role, c.base_percept) for c in library} == {("criterion", "colour"), ("expectation", "location")}
    by = {(c.task, c.role, c.base_percept): c for c in library}
    assert by[("A", "expectation", "location")].model.mean_ == pytest.approx([0.55, 0.25], abs=0.02)
    assert by[("B", "criterion", "colour")].model.mean_ == pytest.approx(COLOURS["blue"], abs=0.01)
    assert all(c.n_demonstrations == 40 and c.teachers == ("t1",) for c in library)


def test_transfer_a_grounded_concept_gives_full_coverage_from_one_demonstration(library):
    data = _demos("C", 30, seed=7)
    for first in range(10):
        learner = GoalLearner(percepts=PERCEPTS, library=library).fit([data[first]])
        assert coverage(learner.goal_, data, learner=learner) == 1.0
        chosen = {(s.role, s.percept): library[s.chosen] for s in learner.selections_}
        assert (chosen["criterion", "colour"].task, chosen["criterion", "colour"].role) == ("A", "criterion")  # red
        assert (chosen["expectation", "location"].task, chosen["expectation", "location"].role) == ("B", "expectation")  # Z2
    grounded = learning_curve(data, library=library, orderings=20, seed=0, learner=GoalLearner(percepts=PERCEPTS))
    continuous = learning_curve(data, orderings=20, seed=0, learner=GoalLearner(percepts=PERCEPTS))
    assert np.all(grounded.coverage == 1.0)
    assert continuous.coverage[0] < 0.2  # one demonstration: a tiny region around it
    assert continuous.coverage[4] < 0.9  # still far from full after five
    first_full = int(np.argmax(continuous.coverage >= 0.95))
    assert continuous.coverage[first_full] >= 0.95 and first_full >= 8  # "needs many"


def test_version_space_prior_prefers_the_more_specific_concept():
    lib = ConceptLibrary(PERCEPTS)
    wide = PerceptModel(sigma_floor=1e-3).fit(np.random.default_rng(0).uniform([0, -1], [1, 1], (300, 2)))
    narrow = PerceptModel(sigma_floor=1e-3).fit(np.random.default_rng(1).uniform([0.4, -0.1], [0.6, 0.1], (300, 2)))
    off = PerceptModel(sigma_floor=1e-3).fit(np.random.default_rng(2).uniform([0.8, 0.8], [0.9, 0.9], (300, 2)))
    for model, task in ((wide, "W"), (narrow, "N"), (off, "O")):
        lib.add("location", model, task=task, role="expectation", n_demonstrations=300)
    learner = GoalLearner(percepts=PERCEPTS, library=lib)
    scores = learner._score_candidates(lib.candidates("location"), np.array([[0.5, 0.0], [0.55, 0.05]]))
    assert [s.concept_id for s in scores] == ["c2", "c1", "c3"]
    assert [s.in_version_space for s in scores] == [True, True, False]
    assert scores[0].posterior + scores[1].posterior == pytest.approx(1.0)
    assert scores[0].posterior > 0.9  # the narrow region is ~25x smaller
    assert scores[2].likelihood == 0.0 and scores[2].posterior == 0.0
    # A value only the wide concept explains leaves it alone in the version space.
    scores = learner._score_candidates(lib.candidates("location"), np.array([[0.5, 0.0], [0.2, 0.7]]))
    assert scores[0].concept_id == "c1" and scores[0].posterior == pytest.approx(1.0)
    assert scores[1].likelihood == 0.5 and not scores[1].in_version_space
    # With a tolerance of one half, the narrow concept is back in and wins on its prior.
    tolerant = GoalLearner(percepts=PERCEPTS, library=lib, consistency_tolerance=0.5)
    assert tolerant._score_candidates(lib.candidates("location"), np.array([[0.5, 0.0], [0.2, 0.7]]))[0].concept_id == "c2"


def test_fallback_when_no_concept_explains_the_data(library):
    # Green objects to Z1: no colour concept covers green, so colour falls back to a
    # continuous model, in the paper's mode and in the choice alike.
    assert {(s.role, s.percept): s.kind for s in GoalLearner(percepts=PERCEPTS, library=library).fit(
        _green_demos()).selections_}["criterion", "colour"] == "new"
    learner = GoalLearner(percepts=PERCEPTS, library=library, paper=True).fit(_green_demos())
    sel = {(s.role, s.percept): s for s in learner.selections_}
    assert sel["criterion", "colour"].fallback and sel["criterion", "colour"].candidates[0].likelihood == 0.0
    assert not sel["expectation", "location"].fallback
    before = len(library)
    new = learner.ground(library)
    # The paper's rule grounds every continuous term: the colour, and where the objects
    # start, which no concept of the library models.
    assert [(c.base_percept, c.role) for c in new] == [("colour", "criterion"), ("location", "criterion")]
    assert len(library) == before + 2
    assert learner.goal_.term("criterion", "colour").concept_id == new[0].id
    assert "G" in library[learner.goal_.term("expectation", "location").concept_id].used_by
    for concept in new:
        library.remove(concept.id)


def test_general_concept_serves_when_the_values_span_several_concepts(library):
    general = library.general("colour")
    assert general.id == "any:colour" and general.id in library and library["any:colour"] is general
    assert general not in list(library) and general.task == "observed"
    # It holds every colour the library has seen (red, blue and green distractors included).
    assert np.all(general.model.membership(library.reference["colour"]))
    assert library.informativeness(general) == 0.0
    # Red, blue and green objects moved to Z1: no colour concept holds them all, a new
    # model of the first few would miss the next colour; "any colour" explains them.
    learner = GoalLearner(percepts=PERCEPTS, library=library).fit(_recoloured(["red", "blue", "green"] * 2))
    sel = {(s.role, s.percept): s for s in learner.selections_}
    assert sel["criterion", "colour"].chosen == "any:colour" and sel["criterion", "colour"].kind == "general"
    assert learner.goal_.term("criterion", "colour").label == "any colour"
    # Grounding adds nothing for it: the observed values define it.
    before = len(library)
    new = learner.ground(library)
    assert all(c.base_percept != "colour" for c in new)
    for c in new:
        library.remove(c.id)
    assert len(library) == before
    # Not stored: a library read back rebuilds the same general concept from its values.
    # (Grounding observed the new demonstrations' values: the general concept was rebuilt.)
    now = library.general("colour")
    assert now is not general and now.n_demonstrations > general.n_demonstrations
    again = ConceptLibrary.from_json(library.to_json(), percepts=PERCEPTS).general("colour")
    assert np.allclose(again.model.tau_, now.model.tau_) and np.allclose(again.model.mean_, now.model.mean_)


def _recoloured(colours):
    demos = _demos("A", len(colours), seed=11)
    out = []
    for d, colour in zip(demos, colours):
        def recolour(state, colour=colour):
            beliefs = list(state.beliefs)
            beliefs[0] = beliefs[0].replace(values={**beliefs[0].values, "colour": COLOURS[colour]})
            return WorldState(tuple(beliefs))
        out.append(Demonstration(recolour(d.start), recolour(d.end), teacher="t2", task="G", id=d.id))
    return out


def _green_demos():
    return _recoloured(["green"] * 6)


def test_goal_evaluation_names_the_failing_model(library):
    learner = GoalLearner(percepts=PERCEPTS, library=library).fit(_demos("C", 3, seed=5))
    goal = learner.goal_
    red_in_z2 = Belief("x", {"colour": COLOURS["red"], "location": [0.55, -0.25]})
    blue_in_z1 = Belief("y", {"colour": COLOURS["blue"], "location": [0.55, 0.25]})
    assert goal.evaluate_expectations(red_in_z2).satisfied
    ev = goal.evaluate_expectations(blue_in_z1)
    assert not ev.satisfied and ev.failed == ("location",) and ev.margin > 1.0
    crit = goal.evaluate_criteria(blue_in_z1)
    assert not crit.satisfied and "colour" in crit.failed
    missing = goal.evaluate_criteria(Belief("z", {"colour": COLOURS["red"]}))
    assert missing.failed == ("location",) and missing.margin == float("inf")


def test_goal_json_round_trip(tmp_path, library):
    learner = GoalLearner(percepts=PERCEPTS, library=library).fit(_demos("C", 3, seed=5))
    path = learner.goal_.save(tmp_path / "goal.json", selections=[s.to_json() for s in learner.selections_])
    again = TaskGoal.load(path)
    assert again.to_json() == learner.goal_.to_json()


def test_rejected_demonstrations_are_kept_with_reasons():
    good = _demos("A", 3, seed=1)
    still = Demonstration(good[0].start, good[0].start, id="still", task="A")
    learner = GoalLearner(percepts=PERCEPTS).fit(good + [still])
    assert [a.demo_id for a in learner.rejected_] == ["still"]
    assert "no belief changed" in learner.rejected_[0].reason
    assert learner.goal_.n_demonstrations == 3
    assert "rejected still" in learner.summary()
    with pytest.raises(NoUsableDemonstrationsError, match="none of the 1 demonstrations is usable.*no belief changed"):
        GoalLearner(percepts=PERCEPTS).fit([still])
    with pytest.raises(NoUsableDemonstrationsError, match="there were none"):
        GoalLearner(percepts=PERCEPTS).fit([], task="A")


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"c": -1}, "c=-1"),
        ({"consistency_tolerance": 1.5}, r"consistency_tolerance=1.5 must be a finite number in \(0, 1.0\]"),
        ({"expectation_support": 0}, "expectation_support=0"),
        ({"outlier_share": 0}, r"outlier_share=0 must be a finite number in \(0, 1.0\)"),
        ({"library": "lib.json"}, "library='lib.json' must be a ConceptLibrary"),
        ({"choice_sets": "yes"}, "choice_sets='yes' must be True or False"),
    ],
)
def test_learner_parameters_are_validated(kwargs, message):
    with pytest.raises(ValueError, match=message):
        GoalLearner(percepts=PERCEPTS, **kwargs).fit(_demos("A", 1, seed=0))


def test_a_library_of_other_percepts_cannot_be_used():
    with pytest.raises(ValueError, match="percept set"):
        GoalLearner(library=ConceptLibrary(PERCEPTS)).fit(make_demonstrations("T1", n=1, teachers=1))


def test_the_synthetic_paper_tasks_transfer():
    library = ConceptLibrary()
    for task, seed in (("T1", 1), ("T2", 2)):
        GoalLearner().fit(make_demonstrations(task, seed=seed)).ground(library)
    for task in ("T3", "T4", "T5"):
        data = make_demonstrations(task, seed=10)
        continuous = coverage(GoalLearner().fit(data).goal_, data)
        grounded = coverage(GoalLearner(library=library).fit(data).goal_, data)
        assert grounded >= continuous, task
    curves = learning_curves_by_teacher(make_demonstrations("T5", seed=4), library=library, orderings=5)
    assert sorted(curves) == [f"teacher{k}" for k in range(1, 6)]
    assert all(len(c.n) == 8 for c in curves.values())


def test_a_region_that_held_the_objects_before_they_moved_is_no_expectation():
    lib = ConceptLibrary(PERCEPTS)
    rng = np.random.default_rng(0)
    everywhere = rng.uniform([0.0, -0.5], [0.7, 0.5], (400, 2))
    lib.observe([WorldState(tuple(Belief(f"b{i}", {"location": p}) for i, p in enumerate(everywhere)))])
    anywhere = lib.add("location", PerceptModel(sigma_floor=1e-3).fit(everywhere), task="A", role="criterion",
                       n_demonstrations=400)
    assert lib.informativeness(anywhere) < 0.05
    ends = np.array([[0.55, 0.25], [0.56, 0.24], [0.54, 0.26]])
    starts = np.array([[0.2, -0.3], [0.25, 0.1], [0.15, 0.3]])
    learner = GoalLearner(percepts=PERCEPTS, library=lib)
    learner._prepare()
    X = ends
    as_criterion = learner._choose("location", X, [anywhere])
    as_expectation = learner._choose("location", X, [anywhere], before=starts)
    by_kind = {s.kind: s for s, _ in as_expectation}
    # Each start it held costs log(rho): "anywhere" (and "any") cannot be what moved them.
    for kind in ("concept", "general"):
        criterion_score = next(s for s, _ in as_criterion if s.kind == kind).log_score
        assert by_kind[kind].log_score == pytest.approx(criterion_score + 3 * math.log(learner.outlier_share))
    assert as_expectation[0][0].kind == "new"
    with pytest.raises(TypeError, match="no parameters"):
        learner.clone(tolerance=0.5)


def _red_to(ends, seed: int) -> list[Demonstration]:
    """Red objects moved to the given end spots, with three distractors each."""
    demos = _demos("A", len(ends), seed)
    out = []
    for d, spot in zip(demos, ends):
        beliefs = list(d.end.beliefs)
        beliefs[0] = beliefs[0].replace(values={**beliefs[0].values, "location": np.asarray(spot, dtype=float)})
        out.append(Demonstration(d.start, WorldState(tuple(beliefs)), teacher="t3", task="D", id=d.id))
    return out


def test_a_concept_that_holds_most_values_is_extended_to_hold_them_all(library):
    z1 = next(c for c in library if (c.task, c.role, c.base_percept) == ("A", "expectation", "location"))
    lo, hi = z1.model.mean_ - z1.model.tau_, z1.model.mean_ + z1.model.tau_  # Z1's model is ~axis-aligned
    inside = [z1.model.mean_, z1.model.mean_ + [0.01, 0.01]]
    # Two spots 3 cm past Z1's far edge: the first is an outlier to every box that has not
    # seen it; after it, the extended box holds the second.
    beyond = [[hi[0] + 0.03, z1.model.mean_[1]], [hi[0] + 0.03, z1.model.mean_[1] + 0.005]]
    learner = GoalLearner(percepts=PERCEPTS, library=library).fit(_red_to(inside + beyond, seed=3))
    sel = {(s.role, s.percept): s for s in learner.selections_}["expectation", "location"]
    assert sel.chosen is None and sel.extended == z1.id and sel.kind == "extension" and not sel.fallback
    scores = {c.kind: c for c in sel.candidates if c.concept_id == z1.id or c.extends == z1.id}
    assert scores["extension"].log_score > scores["concept"].log_score
    term = learner.goal_.term("expectation", "location")
    assert term.concept_id is None
    assert np.all(term.model.membership(np.array(inside + beyond)) == 1)
    assert region_contains(term.model, z1.model, tol=1e-9)
    # Only the far side grew (by the 3 cm and the percept's noise threshold, 2 cm).
    assert term.model.log_volume() > z1.model.log_volume()
    grown_hi = np.max(np.abs(term.model.components_ @ [1.0, 0.0])) * term.model.tau_[0]
    assert float(term.model.mean_ @ [1.0, 0.0]) + grown_hi == pytest.approx(beyond[0][0] + 0.02, abs=2e-3)
    assert float(term.model.mean_ @ [1.0, 0.0]) - grown_hi == pytest.approx(lo[0], abs=2e-3)
    assert f"concept {z1.id} {z1.name!r} extended to hold all 4 values (it held 50%)" in learner.summary()
    # Grounded, the extension is a new concept that generalises the one it grew from.
    scratch = ConceptLibrary.from_json(library.to_json(), percepts=PERCEPTS)
    new = learner.ground(scratch)
    assert [(c.base_percept, c.role, c.task) for c in new] == [("location", "expectation", "D")]
    assert new[0].id in [p.id for p in scratch.parents(scratch[z1.id])]
    # One spot beyond is an outlier, not a reason to grow: Z1 itself is kept.
    one = GoalLearner(percepts=PERCEPTS, library=library).fit(_red_to(inside + beyond[:1], seed=3))
    assert {(s.role, s.percept): s for s in one.selections_}["expectation", "location"].chosen == z1.id
    # The paper's learner falls back to a continuous model.
    paper = GoalLearner(percepts=PERCEPTS, library=library, paper=True).fit(_red_to(inside + beyond, 3))
    assert {(s.role, s.percept): s for s in paper.selections_}["expectation", "location"].fallback


def test_a_concept_chosen_is_refined_by_the_values_it_explains(library):
    z1 = next(c for c in library if (c.task, c.role, c.base_percept) == ("A", "expectation", "location"))
    # Spots spread over Z1 (along its axes, within 0.8 of its half-widths).
    offsets = [(-0.8, -0.8), (0.8, 0.8), (0.8, -0.8), (-0.8, 0.8), (0.0, 0.0)]
    ends = [z1.model.mean_ + (a * z1.model.tau_[0]) * z1.model.components_[0] + (b * z1.model.tau_[1]) * z1.model.components_[1]
            for a, b in offsets]
    learner = GoalLearner(percepts=PERCEPTS, library=library).fit(_red_to(ends, seed=5))
    term = learner.goal_.term("expectation", "location")
    assert term.concept_id == z1.id
    # The pooled model: the concept's 40 values (as its mean and sigma state them) and 5 more.
    expected = (40 * z1.model.mean_ + np.sum(ends, axis=0)) / 45
    assert term.model.n_samples_ == 45 and term.model.mean_ == pytest.approx(expected)
    assert np.all(term.model.membership(np.array(ends)) == 1)


def test_a_far_end_spot_is_an_outlier_and_grows_nothing(library):
    z1 = next(c for c in library if (c.task, c.role, c.base_percept) == ("A", "expectation", "location"))
    # Two spots in Z1 and one at the start band's far corner: a box grown to it would span
    # the band, where the objects lay before they were moved.
    ends = [z1.model.mean_, z1.model.mean_, [0.10, -0.40]]
    learner = GoalLearner(percepts=PERCEPTS, library=library).fit(_red_to(ends, seed=4))
    sel = {(s.role, s.percept): s for s in learner.selections_}["expectation", "location"]
    assert sel.chosen == z1.id
    grown = next(c for c in sel.candidates if c.extends == z1.id)
    assert grown.log_score < sel.candidates[0].log_score
    # Nor does it refine the concept: the term pools the two spots Z1 holds, not the third.
    term = learner.goal_.term("expectation", "location")
    assert term.model.n_samples_ == 42
    assert term.model.mean_ == pytest.approx((40 * z1.model.mean_ + 2 * z1.model.mean_) / 42)
    assert term.model.membership(np.array([0.10, -0.40])) == 0


def test_one_place_in_two_frames_is_modelled_in_one_of_them_hand_computed():
    from learning.learner import _one_frame

    def candidate(name: str, kind: str, score: float) -> tuple[CandidateScore, None]:
        return CandidateScore(name, name, kind, score, 0.0, 1.0), None

    # The place in the table's frame: a region h1 (S = 2) or "any" (S = 0); in the shelf's
    # frame: h2 (S = 1) or "any" (S = 0). The group's hypotheses: h1 with the shelf frame
    # "any" (2), h2 with the table frame "any" (1), "any" in both (0), so
    # Z = e^2 + e^1 + e^0 = 11.107: not the product of two independent terms, which would
    # have taken h1 and h2 together, the same places counted as evidence twice.
    marginal, everywhere = _one_frame({
        "location": [candidate("h1", CONCEPT, 2.0), candidate("any", GENERAL, 0.0)],
        "shelf_location": [candidate("h2", CONCEPT, 1.0), candidate("any", GENERAL, 0.0)],
    })
    z = math.exp(2) + math.exp(1) + 1.0
    table, shelf = ([(s.name, s.posterior) for s, _ in marginal[p]] for p in ("location", "shelf_location"))
    assert everywhere == 0.0
    # The table's frame carries the place: h1 first, P = e^2 / Z; its "any" is every
    # hypothesis that puts the place elsewhere, (e + 1) / Z.
    assert table[0] == ("h1", pytest.approx(math.exp(2) / z)) and table[1] == ("any", pytest.approx((math.e + 1) / z))
    # The shelf's frame is "any" (the group's choice first), P = (e^2 + 1) / Z; h2, e / Z.
    assert shelf[0] == ("any", pytest.approx((math.exp(2) + 1) / z)) and shelf[1] == ("h2", pytest.approx(math.e / z))
    for rows in marginal.values():
        assert sum(math.exp(s.log_score) for s, _ in rows) == pytest.approx(z)


def test_a_new_place_is_one_hypothesis_whatever_frame_it_is_drawn_in_hand_computed():
    from learning.choice import NEW
    from learning.learner import _new_places_priced, _one_frame

    def candidate(name: str, kind: str, score: float) -> tuple[CandidateScore, None]:
        return CandidateScore(name if kind != NEW else None, name, kind, score, 0.0, 1.0), None

    # Two end spots that lie close together in either frame: a new model of them scores 2 in
    # each; the library's "right side" (table frame) holds them, S = 1.5; "any", 0. Each
    # frame's new model is the one new place drawn in that frame: prior 1/2, 2 - log 2 =
    # 1.307 < 1.5, and the library's concept is chosen. Unpriced, the new model won (2 > 1.5).
    scored = {"location": [candidate("new model", NEW, 2.0), candidate("right side", CONCEPT, 1.5),
                           candidate("any", GENERAL, 0.0)],
              "shelf_location": [candidate("new model", NEW, 2.0), candidate("any", GENERAL, 0.0)]}
    assert _one_frame(scored)[0]["location"][0][0].name == "new model"
    marginal, _ = _one_frame(_new_places_priced(scored))
    table = {s.name: s.posterior for s, _ in marginal["location"]}
    assert marginal["location"][0][0].name == "right side"
    # Z = e^1.5 + 2 e^2 / 2 + e^0: the two frames' new models together weigh what one new
    # place unpriced did.
    z = math.exp(1.5) + math.exp(2.0) + 1.0
    assert table["right side"] == pytest.approx(math.exp(1.5) / z)
    assert table["new model"] == pytest.approx(math.exp(2.0) / 2 / z)


def test_hc_joint_weighs_a_new_place_by_its_prior_as_the_expectations_do():
    import dataclasses as dc

    from learning.choice import NEW
    from learning.joint import score
    from learning.kinds import GroupHypothesis, fixed
    from learning.learner import new_place_prior

    # One value, held by a box that holds half of the two values seen: under strong sampling
    # log(0.99 / 0.5 + 0.01) = 0.688 nats; a new place in one of two frames adds log 1/2.
    X, U = np.array([[0.0]]), np.array([[0.0], [1.0]])
    box = PerceptModel(c=1.0, sigma_floor=0.1).fit(X)
    h = GroupHypothesis("new model", NEW, {"location": 0}, (fixed(box, X, U, np.array([[0]])),))
    assert score([h], 0.01) == pytest.approx(math.log(0.99 / 0.5 + 0.01))
    priced = dc.replace(h, log_prior=new_place_prior(2))
    assert score([priced], 0.01) == pytest.approx(math.log(0.99 / 0.5 + 0.01) - math.log(2))


def test_a_learned_goal_places_its_objects_in_one_frame_per_role():
    from learning.synthetic import make_demonstrations as synthetic

    lib = ConceptLibrary()
    for task, seed in (("T1", 1), ("T2", 2)):
        GoalLearner().fit(synthetic(task, seed=seed)).ground(lib)
    demos = synthetic("T5", seed=3)
    learner = GoalLearner(library=lib).fit(demos, task="T5")
    for role in ("criterion", "expectation"):
        sels = {s.percept: s for s in learner.selections_ if s.role == role}
        kinds = [sels[p].kind for p in ("location", "shelf_location")]
        assert kinds.count(GENERAL) >= 1, (role, kinds)
        for sel in sels.values():
            assert sum(c.posterior for c in sel.candidates) == pytest.approx(1.0)
    # Each frame on its own, as before: both terms informative where the objects end.
    alone = GoalLearner(library=lib, frame_groups=()).fit(demos, task="T5")
    kinds = {s.percept: s.kind for s in alone.selections_ if s.role == "expectation"}
    assert GENERAL not in (kinds["location"], kinds["shelf_location"])
    # The same choice whatever the order of the demonstrations.
    shuffled = GoalLearner(library=lib).fit(demos[::-1], task="T5")
    assert shuffled.goal_.to_json() == learner.goal_.to_json()


def test_a_first_task_grounds_each_place_in_one_frame_and_keeps_its_goal():
    from learning.synthetic import make_demonstrations as synthetic

    def places(library: ConceptLibrary) -> list[tuple[str, str]]:
        return sorted((c.role, c.base_percept) for c in library if c.base_percept in ("location", "shelf_location"))

    ours, papers = ConceptLibrary(), ConceptLibrary()
    learner = GoalLearner().fit(synthetic("T2", seed=2))
    goal_before = learner.goal_.to_json()
    learner.ground(ours)
    paper = GoalLearner(paper=True).fit(synthetic("T2", seed=2))
    paper.ground(papers)
    # T2's objects end on the right side of the table, wherever the shelf stands: the table's
    # frame holds them tighter, so that is where "right side of the table" is grounded.
    assert ("expectation", "location") in places(ours) and ("expectation", "shelf_location") not in places(ours)
    assert [r for r, _ in places(ours)].count("criterion") == 1
    # Each role's place in the frame its values are tightest in (the smaller volume of its two
    # models), for T2 and for T1, whose objects end on the shelf, wherever it stands.
    t1 = GoalLearner().fit(synthetic("T1", seed=1))
    t1_library = ConceptLibrary()
    t1.ground(t1_library)
    assert places(t1_library) == [("expectation", "shelf_location")]
    for fitted, library in ((learner, ours), (t1, t1_library)):
        for role, percept in places(library):
            volume = {p: fitted.goal_.term(role, p).model.log_volume() for p in ("location", "shelf_location")}
            assert percept == min(volume, key=volume.get), (fitted.task_, role, volume)
    # The paper grounded every term; and the goal itself is the one learned, terms and models.
    assert places(papers) == sorted((r, p) for r in ("criterion", "expectation") for p in ("location", "shelf_location"))
    after = learner.goal_.to_json()
    for role in ("criteria", "expectations"):
        assert [t["model"] for t in after[role]] == [t["model"] for t in goal_before[role]]
    kept = {t["percept"] for t in after["expectations"] if t["concept_id"] is None}
    assert kept == {"shelf_location"}
    # A later task to the same side finds the one version of it.
    ours_t4 = GoalLearner(library=ours).fit(synthetic("T4", seed=3))
    chosen = {s.percept: s for s in ours_t4.selections_ if s.role == "expectation"}
    right = next(c for c in ours if (c.role, c.base_percept) == ("expectation", "location"))
    assert chosen["location"].chosen == right.id and chosen["shelf_location"].kind == GENERAL


def test_a_first_task_grounds_no_concept_of_what_its_values_do_not_tell_from_any():
    from learning.synthetic import make_demonstrations as synthetic

    library, papers = ConceptLibrary(), ConceptLibrary()
    learner = GoalLearner().fit(synthetic("T1", seed=1))
    goal_before = learner.goal_.to_json()
    grounded = {(c.role, c.base_percept) for c in learner.ground(library)}
    # T1's markers come in every colour and start anywhere on the table: the general concept
    # explains their hues and start places better than a model of them, so neither becomes a
    # concept; the kind and the shelf do.
    assert ("criterion", "hue") not in grounded
    assert not grounded & {("criterion", "location"), ("criterion", "shelf_location")}
    assert {("criterion", p) for p in ("width", "height", "corners", "area")} | {("expectation", "shelf_location")} \
        == grounded
    # Each term held back says why: "any" explains it, or its place is in the other frame.
    assert learner.held_back_[("criterion", "hue")] == "'any colour' explains its values as well"
    assert "explains its values as well" in learner.held_back_[("criterion", "location")]
    assert learner.held_back_[("expectation", "location")] == "its place is grounded in another frame"
    # The goal is the one learned: every term and model as before, the hue a continuous model.
    after = learner.goal_.to_json()
    for role in ("criteria", "expectations"):
        assert [t["model"] for t in after[role]] == [t["model"] for t in goal_before[role]]
    assert next(t for t in learner.goal_.criteria if t.percept == "hue").concept_id is None
    # The paper's rule grounds every term; T2's green tea bags ground "green".
    GoalLearner(paper=True).fit(synthetic("T1", seed=1)).ground(papers)
    assert ("criterion", "hue") in {(c.role, c.base_percept) for c in papers}
    t2 = GoalLearner().fit(synthetic("T2", seed=2))
    assert ("criterion", "hue") in {(c.role, c.base_percept) for c in t2.ground(library)}


def test_a_place_that_set_the_moved_objects_apart_from_none_of_the_others_is_not_learned():
    from learning.synthetic import make_demonstrations as synthetic

    lib = ConceptLibrary()
    for task, seed in (("T1", 1), ("T2", 2)):
        GoalLearner().fit(synthetic(task, seed=seed)).ground(lib)
    right = next(c for c in lib if (c.role, c.base_percept) == ("expectation", "location"))
    green = next(c for c in lib if (c.base_percept, c.task) == ("hue", "T2"))
    # The synthetic T3 demonstrations whose green tea bag started on the right side of the
    # table (T2's concept), each scene without its other green objects, so that the tea bag
    # moved was the only one to choose; and the same scenes with a second green tea bag the
    # teacher passed over on the left (the first's mirror image).
    alone, passed_over = [], []
    for demo in synthetic("T3", seed=6):
        moved = analyse_demonstration(demo).start_belief
        p_W = np.asarray(moved.values["location"])
        mirror = p_W * [1.0, -1.0]
        if not (right.model.membership(p_W[None])[0] and not right.model.membership(mirror[None])[0]):
            continue
        others = {b.id for b in demo.start.beliefs if b.id != moved.id and green.model.membership(b.values["hue"][None])[0]}

        def without(state: WorldState, *extra: Belief) -> WorldState:
            return WorldState((*(b for b in state.beliefs if b.id not in others), *extra))

        alone.append(dataclasses.replace(demo, start=without(demo.start), end=without(demo.end)))
        decoy = Belief("decoy", {**moved.values, "location": mirror})
        passed_over.append(dataclasses.replace(demo, start=without(demo.start, decoy), end=without(demo.end, decoy)))
    assert len(alone) >= 5

    def place(demos: list[Demonstration], **params) -> tuple[str, float]:
        sel = next(s for s in GoalLearner(library=lib, **params).fit(demos, task="T3").selections_
                   if (s.role, s.percept) == ("criterion", "location"))
        return sel.chosen, sel.candidates[0].log_share

    # Sized by everything seen (the default), the right side holds about half of it, and
    # every demonstration inside it is evidence for it.
    assert place(alone)[0] == right.id
    # Sized by the choices: no other green tea bag could have been taken, so the side set
    # the moved one apart from nothing and is not learned (the region chosen holds
    # everything seen).
    assert place(alone, choice_sets=True)[1] == 0.0
    # With one passed over on the left in every scene, the side holds one of two choices:
    # log 1.99 for it per demonstration.
    assert place(passed_over, choice_sets=True)[0] == right.id
    # And the choice does not depend on the order of the demonstrations.
    goals = [GoalLearner(library=lib, choice_sets=True).fit(d, task="T3").goal_.to_json()
             for d in (passed_over, passed_over[::-1])]
    assert goals[0] == goals[1]


@pytest.mark.parametrize("groups", [(("location",),), (("location", "nowhere"),), "location", (("hue", "hue"),),
                                    (("location", "shelf_location"), ("shelf_location", "hue"))])
def test_bad_frame_groups_are_refused_with_the_value(groups):
    with pytest.raises(ValueError, match="frame_groups="):
        GoalLearner(library=ConceptLibrary(), frame_groups=groups).fit(_demos("A", 3, 0))


def test_a_place_is_a_box_square_with_its_frame_and_the_papers_learner_keeps_the_principal_axes():
    from learning.synthetic import make_demonstrations as synthetic

    demos = synthetic("T2", seed=2)
    goal = GoalLearner().fit(demos).goal_
    terms = {(t.role, t.percept): t.model for t in goal.criteria + goal.expectations}
    assert terms[("expectation", "location")].axes == "frame"
    assert np.array_equal(terms[("expectation", "location")].components_, np.eye(2))
    # What is not a place keeps the paper's principal axes.
    assert terms[("criterion", "hue")].axes == "pca"
    for learner in (GoalLearner(paper=True), GoalLearner(place_axes="pca")):
        goal = learner.fit(demos).goal_
        model = {(t.role, t.percept): t.model for t in goal.criteria + goal.expectations}[("expectation", "location")]
        assert model.axes == "pca"
    with pytest.raises(ValueError, match=r"place_axes='diagonal' must be one of \('pca', 'frame'\)"):
        GoalLearner(place_axes="diagonal").fit(demos)
