"""Questions: the information gain of a hand-computed case, what each kind of answer does to
the choice, the exact joint posterior against brute force, and a noisy teacher."""

import itertools
import math

import numpy as np
import pytest

from learning import ConceptLibrary, GoalLearner
from learning.choice import CONCEPT, EXTENSION, GENERAL, NEW
from learning.goal import CRITERION, EXPECTATION
from learning.learner import CandidateScore
from learning.model import PerceptModel
from learning.questions import (
    DONE,
    FEATURE,
    INDEPENDENT,
    LABEL,
    NO,
    PLACEMENT,
    SKIP,
    YES,
    AskingLearner,
    HypothesisSpace,
    Question,
    Slot,
    read_replies,
)
from learning.synthetic import make_demonstrations
from perception.files import DataFormatError

EPS = 0.01  # the answer noise: the learner's outlier share


def _box(centre, half: float) -> PerceptModel:
    """A region: the box of half-width `half` around `centre`."""
    return PerceptModel(c=1.0, sigma_floor=half).fit(np.atleast_1d(np.asarray(centre, dtype=float))[None, :])


def _slot(role: str, percept: str, regions: list[tuple[str, str, PerceptModel, float]]) -> Slot:
    """A slot of (name, kind, region, posterior) candidates, scored by log posterior."""
    candidates = tuple(CandidateScore(name if kind != NEW else None, name, kind, math.log(p), p, 1.0)
                       for name, kind, _, p in regions)
    return Slot(role, percept, candidates, tuple(r for _, _, r, _ in regions), np.zeros((1, regions[0][2].n_features_in_)),
                0.01)


def _two_hypotheses() -> HypothesisSpace:
    # hC's width: "wide" (0.02-0.08 m) with posterior 0.7, "narrow" (0.015-0.025 m) 0.3; hE: one
    # region, far from the object.
    width = _slot(CRITERION, "width", [("wide", CONCEPT, _box(0.05, 0.03), 0.7),
                                       ("narrow", CONCEPT, _box(0.02, 0.005), 0.3)])
    where = _slot(EXPECTATION, "location", [("target", CONCEPT, _box([0.5, 0.3], 0.05), 1.0)])
    return HypothesisSpace([width, where], answer_noise=EPS)


OBJECT = Question(LABEL, "o", values={"width": [0.06], "location": [0.1, 0.1]})


def test_the_information_gain_of_a_label_query_on_two_hypotheses_hand_computed():
    space = _two_hypotheses()
    # "wide" holds the 6 cm object, "narrow" does not; hE does not hold it where it lies: the
    # answer is yes exactly under "wide".
    assert space.p_true(OBJECT) == pytest.approx(0.7)
    assert space.p_true(OBJECT, dependence=INDEPENDENT) == pytest.approx(0.7)
    # With the answer noise: P(yes) = 0.01 + 0.98 * 0.7 = 0.696.
    assert space.p_yes(OBJECT) == pytest.approx(0.696)
    # IG = H_b(0.696) - H_b(0.01) = 0.61422 - 0.05600 nats.
    h = lambda p: -(p * math.log(p) + (1 - p) * math.log(1 - p))
    assert space.gain(OBJECT) == pytest.approx(h(0.696) - h(0.01))
    assert space.gain(OBJECT) == pytest.approx(0.55821, abs=1e-5)
    # A yes: wide 0.7 * 0.99 / (0.7 * 0.99 + 0.3 * 0.01) = 0.99569.
    assert space.answered(OBJECT, YES).marginals()[0][0] == pytest.approx(0.99569, abs=1e-5)
    # An object both regions hold, or neither, is worth nothing to ask about.
    for width in (0.022, 0.2):
        settled = Question(LABEL, "p", values={"width": [width], "location": [0.1, 0.1]})
        assert space.gain(settled) == pytest.approx(0.0, abs=1e-9)
    assert space.answered(OBJECT, SKIP).marginals()[0] == pytest.approx([0.7, 0.3])


def test_the_expected_error_reduction_of_a_label_query_on_two_hypotheses_hand_computed():
    space = _two_hypotheses()
    # The goal's decisions on the object: hC ("wide" chosen, it holds the object: select it,
    # wrong with P 0.3) and hE (its one region does not hold the object: not done, never wrong).
    width, where = space.slots
    items = [(CRITERION, {0: width.holds([0.06])}), (EXPECTATION, {1: where.holds([0.1, 0.1])})]
    assert space.decision_risk(items) == pytest.approx(0.3)
    # After a yes (P 0.696): wide 0.99569, still selected, wrong with P 0.00431; after a no
    # (P 0.304): wide 0.02303, "narrow" chosen and the object not selected, wrong with P
    # 0.02303. Expected wrong decisions after asking: 0.696 x 0.00431 + 0.304 x 0.02303.
    yes, no = space.answered(OBJECT, YES), space.answered(OBJECT, NO)
    assert yes.decision_risk(items) == pytest.approx(1 - 0.99569, abs=1e-5)
    assert no.decision_risk(items) == pytest.approx(0.02303, abs=1e-5)
    after = 0.696 * (1 - 0.99569) + 0.304 * 0.02303
    assert 0.3 - after == pytest.approx(0.2900, abs=1e-4)
    # An object both regions hold leaves nothing to correct.
    settled = [(CRITERION, {0: width.holds([0.022])})]
    assert space.decision_risk(settled) == pytest.approx(0.0)


def test_a_no_excludes_the_concept_that_accepted_the_object():
    space = _two_hypotheses()
    assert space.most_probable() == [0, 0]  # "wide"
    after = space.answered(OBJECT, NO)
    # wide: 0.7 * 0.01 / (0.7 * 0.01 + 0.3 * 0.99) = 0.02303; "narrow" is chosen.
    assert after.marginals()[0][0] == pytest.approx(0.02303, abs=1e-5)
    assert after.most_probable() == [1, 0]


def test_a_no_with_two_terms_that_accept_the_object_blames_one_of_them_not_both():
    hue = _slot(CRITERION, "hue", [("any colour", GENERAL, _box(0.5, 1.0), 0.9), ("red", CONCEPT, _box(0.1, 0.05), 0.1)])
    width = _slot(CRITERION, "width", [("any width", GENERAL, _box(0.05, 1.0), 0.9),
                                       ("narrow", CONCEPT, _box(0.02, 0.005), 0.1)])
    where = _slot(EXPECTATION, "location", [("target", CONCEPT, _box([0.5, 0.3], 0.05), 1.0)])
    space = HypothesisSpace([hue, width, where], answer_noise=EPS)
    blue_book = Question(LABEL, "b", values={"hue": [0.6], "width": [0.09], "location": [0.1, 0.1]})
    after = space.answered(blue_book, NO)
    # Each term alone is excluded with P 0.1 / (0.1 + 0.09 * 0.99 ...): the joint where both
    # accept falls to epsilon; one of the two is blamed (the first, on a tie), not both.
    chosen = after.most_probable()
    assert sorted(chosen[:2]) == [0, 1]
    for m in after.marginals()[:2]:
        assert 0.4 < m[1] < 0.6


def _joint_log(space: HypothesisSpace, answers: list[tuple[Question, str]], combo: tuple[int, ...]) -> float:
    """log P(joint hypothesis `combo`, answers), by the definition."""
    slots = space.slots
    logp = sum(s.log_scores[c] for s, c in zip(slots, combo))
    for q, reply in answers:
        c_hold = all(s.holds(q.values[s.percept])[c] for s, c in zip(slots, combo)
                     if s.role == CRITERION and s.percept in q.values)
        e_hold = all(s.holds(q.values[s.percept])[c] for s, c in zip(slots, combo)
                     if s.role == EXPECTATION and s.percept in q.values)
        logp += math.log(1 - EPS) if (c_hold and not e_hold) == (reply == YES) else math.log(EPS)
    return logp


def _joint_weight(space: HypothesisSpace, answers: list[tuple[Question, str]], combo: tuple[int, ...]) -> float:
    return math.exp(_joint_log(space, answers, combo))


def _total_weight(space: HypothesisSpace, answers: list[tuple[Question, str]]) -> float:
    return sum(_joint_weight(space, answers, combo)
               for combo in itertools.product(*[range(len(s.candidates)) for s in space.slots]))


def _brute_force(space: HypothesisSpace, answers: list[tuple[Question, str]]) -> tuple[list[np.ndarray], tuple[int, ...]]:
    """Marginals and the most probable joint hypothesis by enumerating every joint one."""
    slots = space.slots
    joint = {combo: _joint_log(space, answers, combo)
             for combo in itertools.product(*[range(len(s.candidates)) for s in slots])}
    top = max(joint.values())
    weights = {k: math.exp(v - top) for k, v in joint.items()}
    total = sum(weights.values())
    marginals = [np.zeros(len(s.candidates)) for s in slots]
    for combo, w in weights.items():
        for i, c in enumerate(combo):
            marginals[i][c] += w / total
    return marginals, max(joint, key=joint.get)


def test_the_joint_posterior_after_no_answers_is_exact():
    rng = np.random.default_rng(4)
    slots = []
    for percept in ("a", "b", "c"):
        regions = [(f"{percept}{k}", CONCEPT, _box(rng.uniform(0, 1), rng.uniform(0.1, 0.5)), p)
                   for k, p in enumerate(rng.dirichlet(np.ones(3)))]
        slots.append(_slot(CRITERION, percept, regions))
    slots.append(_slot(EXPECTATION, "a", [("e0", CONCEPT, _box(0.9, 0.05), 0.6), ("e1", CONCEPT, _box(0.3, 0.3), 0.4)]))
    space = HypothesisSpace(slots, answer_noise=EPS)
    answers = []
    for k in range(3):
        q = Question(LABEL, f"o{k}", values={p: [rng.uniform(0, 1)] for p in "abc"})
        answers.append((q, NO))
        space = space.answered(q, NO)
    marginals, best = _brute_force(space, answers)
    for mine, truth in zip(space.marginals(), marginals):
        assert mine == pytest.approx(truth, abs=1e-9)
    assert tuple(space.most_probable()) == best
    # The chance of a yes to one more question, as the joint says it.
    q = Question(LABEL, "new", values={p: [rng.uniform(0, 1)] for p in "abc"})
    slots = space.slots
    c_hold = [s.holds(q.values[s.percept]) for s in slots[:3]]
    e_hold = slots[3].holds(q.values["a"])
    joint = 0.0
    for combo in itertools.product(*[range(len(s.candidates)) for s in slots]):
        w = _joint_weight(space, answers, combo)
        joint += w * (all(c_hold[i][c] for i, c in enumerate(combo[:3])) and not e_hold[combo[3]])
    assert space.p_true(q, dependence=INDEPENDENT) == pytest.approx(joint / _total_weight(space, answers), abs=1e-9)


@pytest.fixture(scope="module")
def library() -> ConceptLibrary:
    lib = ConceptLibrary()
    for task, seed in (("T1", 1), ("T2", 2)):
        GoalLearner().fit(make_demonstrations(task, seed=seed)).ground(lib)
    return lib


def test_a_feature_answer_puts_the_general_concept_in_place(library):
    asker = AskingLearner(GoalLearner(library=library)).fit(make_demonstrations("T5", seed=3)[:2], task="T5")
    before = asker.goal_.term(CRITERION, "hue")
    assert before.concept_id != "any:hue"
    colour = next(q for q in asker.feature_questions() if q.subject == "colour" and q.role == CRITERION)
    assert colour.text == "Does the colour matter?" and colour.percepts == ("hue",)
    exchange = asker.tell(colour, NO, by="test")
    after = asker.goal_.term(CRITERION, "hue")
    assert after.concept_id == "any:hue" and after.label == "any colour"
    selection = next(s for s in asker.selections_ if s.role == CRITERION and s.percept == "hue")
    assert selection.kind == GENERAL and selection.candidates[0].posterior > 0.9
    assert [c.percept for c in exchange.changes] == ["hue"] and exchange.changes[0].after == "any colour"
    # Asked once, a question is not asked again.
    assert all(q.question.key() != colour.key() for q in asker.score(asker.feature_questions()))
    # Every other term is as the demonstrations alone chose it.
    alone = GoalLearner(library=library).fit(make_demonstrations("T5", seed=3)[:2], task="T5").goal_
    for role in (CRITERION, EXPECTATION):
        for t in (alone.criteria if role == CRITERION else alone.expectations):
            if t.percept != "hue":
                assert asker.goal_.term(role, t.percept).concept_id == t.concept_id


def test_questions_are_chosen_by_their_gain_per_cost_unless_asked_to_count_wrong_decisions(library):
    demos = make_demonstrations("T5", seed=3)
    asker_pool = [Question(LABEL, f"o{b.id}", values=dict(b.values)) for b in demos[3].start.beliefs]
    by_gain = AskingLearner(GoalLearner(library=library)).fit(demos[:2], task="T5")
    pool = asker_pool + by_gain.feature_questions()
    scored = by_gain.score(pool)
    # The default: each question's value is its information gain over its cost, best first, and
    # no wrong decisions are counted (none is claimed in what is shown).
    assert scored and all(q.value == pytest.approx(q.gain / q.cost) for q in scored)
    assert [q.value for q in scored] == sorted((q.value for q in scored), reverse=True)
    assert all(q.error_drop is None for q in scored) and "wrong decisions" not in scored[0].describe
    assert by_gain.next_question(pool).question.key() == scored[0].question.key()
    # choose_by="error": the value is the expected drop of the wrong decisions, over the cost.
    by_error = AskingLearner(GoalLearner(library=library), choose_by="error").fit(demos[:2], task="T5")
    counted = by_error.score(pool)
    assert all(q.error_drop is not None and q.error_drop >= 0.0 for q in counted)
    assert all(q.value == pytest.approx(q.error_drop / q.cost) for q in counted)
    assert "expected to correct" in counted[0].describe
    with pytest.raises(ValueError, match="choose_by='x'"):
        AskingLearner(GoalLearner(library=library), choose_by="x").fit(demos[:2], task="T5")


def test_with_no_answers_the_goal_is_the_learners(library):
    demos = make_demonstrations("T4", seed=5)[:3]
    asker = AskingLearner(GoalLearner(library=library)).fit(demos, task="T4")
    alone = GoalLearner(library=library).fit(demos, task="T4").goal_
    assert asker.goal_.to_json() == alone.to_json()


def _synthetic_t3_truth(values) -> bool:
    """Synthetic T3: a green tea bag on the table (off the shelf), not yet on the shelf."""
    on_shelf = abs(values["shelf_location"][0]) < 0.1 and abs(values["shelf_location"][1]) < 0.15
    return not on_shelf


def _asked_about_t3(library, *, answer_noise, wrong_every):
    """T3 learned from 2 demonstrations, then told about every object of four more scenes
    and every feature, each `wrong_every`-th answer wrong (0: none)."""
    demos = make_demonstrations("T3", seed=6)
    asker = AskingLearner(GoalLearner(library=library), budget=100, answer_noise=answer_noise).fit(
        demos[:2], task="T3")
    questions = [Question(LABEL, f"{k}:{b.id}", values=dict(b.values), label=b.truth)
                 for k, d in enumerate(demos[2:6]) for b in d.start.beliefs]
    questions += asker.feature_questions()
    wrong = 0
    for k, q in enumerate(questions):
        if q.kind == LABEL:
            truth = q.label == "green_teabag" and _synthetic_t3_truth(q.values)
        else:
            # Where a green tea bag starts does not decide whether it is moved (from the table
            # to the shelf, what is not on the shelf is on the table); where it ends does.
            truth = (q.role == EXPECTATION and q.subject == "location") or (
                q.role == CRITERION and q.subject in ("colour", "shape"))
        reply = YES if truth else NO
        if wrong_every and k % wrong_every == 4:
            reply, wrong = (NO if reply == YES else YES), wrong + 1
        asker.tell(q, reply, by="noisy")
    terms = {(t.role, t.percept): (t.concept_id, t.model.n_features_in_) for t in (*asker.goal_.criteria,
                                                                                  *asker.goal_.expectations)}
    kinds = {(s.role, s.percept): s.kind for s in asker.selections_}
    return asker, wrong, terms, kinds


def test_a_noisy_teacher_does_not_make_the_learner_reject_every_concept(library):
    alone = {(s.role, s.percept): s.kind
             for s in AskingLearner(GoalLearner(library=library)).fit(make_demonstrations("T3", seed=6)[:2],
                                                                      task="T3").selections_}
    _, _, right, right_kinds = _asked_about_t3(library, answer_noise=0.1, wrong_every=0)
    # Every term a grounded concept, but where the objects are: they start anywhere (T1's
    # start places were not told from "anywhere", so no concept was made of them), and one
    # frame models where they end ("on the shelf"), the other is "any".
    place = {(CRITERION, "location"): GENERAL, (CRITERION, "shelf_location"): GENERAL,
             (EXPECTATION, "location"): GENERAL, (EXPECTATION, "shelf_location"): CONCEPT}
    assert right_kinds == {**{key: CONCEPT for key in right_kinds}, **place}
    # One answer in ten wrong, three in all, one of them a "yes" about an object that is no
    # tea bag. A learner that knows its teacher's error rate keeps every term as the right
    # answers gave it: each wrong answer is an outlier.
    right_asker = _asked_about_t3(library, answer_noise=0.1, wrong_every=0)[0]
    asker, wrong, terms, kinds = _asked_about_t3(library, answer_noise=0.1, wrong_every=10)
    assert len(asker.exchanges_) >= 30 and wrong >= 3
    assert any(e.reply == YES and e.question.question.kind == LABEL and e.question.question.label != "green_teabag"
               for e in asker.exchanges_)
    # The kind is one hypothesis to the learner (docs/learner.md, "One kind, one hypothesis"),
    # four slots to the questions: a wrong "yes" on an object unlike a tea bag in width only
    # may leave that one percept "any" while the others keep the tea bag's; the goal decides
    # every object as the right answers' goal does.
    shape = {(CRITERION, p) for p in ("width", "height", "corners", "area")}
    assert {k: v for k, v in terms.items() if k not in shape} == {k: v for k, v in right.items() if k not in shape}
    assert all(terms[k] == right[k] or kinds[k] == GENERAL for k in shape)
    assert sum(terms[k] == right[k] for k in shape) >= 3
    beliefs = [b for d in make_demonstrations("T3", seed=7) for b in d.start.beliefs]
    values = {p: np.array([b.values[p] for b in beliefs]) for p in beliefs[0].values}

    def selected(goal):
        return goal.criteria_members(values) & ~goal.expectation_members(values)

    assert len(beliefs) >= 300 and np.array_equal(selected(asker.goal_), selected(right_asker.goal_))
    # The same answers taken as all but certain (noise 1e-9): the wrong "yes" rules the tea
    # bag's shape out. The wrong answers matter; the answer noise is what absorbs them.
    _, _, trusting, trusting_kinds = _asked_about_t3(library, answer_noise=1e-9, wrong_every=10)
    assert {trusting_kinds[CRITERION, p] for p in ("width", "height", "area")} == {GENERAL}
    # At the default noise (the learner's outlier share, 0.01) no term falls back to a new
    # model; the colour, the kind's corners and hE are still the concepts the demonstrations
    # chose (a wrong yes on a marker makes "any width" as likely as "tea bag"). Where the
    # objects start is "anywhere", or T2's start place (left of the table) grown over the
    # table to hold every green tea bag answered "yes": the "no"s about objects on the shelf
    # are as well explained by it, and a wrong "the location does not matter" weighs
    # against it no more than one answer does.
    default, _, _, default_kinds = _asked_about_t3(library, answer_noise=None, wrong_every=10)
    assert NEW not in set(default_kinds.values()), default_kinds
    for key in ((CRITERION, "hue"), (CRITERION, "corners")):
        assert default_kinds[key] == alone[key] == CONCEPT, key
    for key, kind in place.items():
        if key == (CRITERION, "location"):
            assert alone[key] == kind and default_kinds[key] in (GENERAL, EXTENSION), key
            start = default.goal_.term(*key)
            t2_start = next(c for c in library if (c.task, c.role, c.base_percept) == ("T2", CRITERION, "location"))
            chosen = next(sel for sel in default.selections_ if (sel.role, sel.percept) == key)
            assert chosen.chosen == "any:location" or chosen.extended == t2_start.id, chosen
            held = [b.values["location"] for d in make_demonstrations("T3", seed=6)[2:6] for b in d.start.beliefs
                    if b.truth == "green_teabag" and _synthetic_t3_truth(b.values)]
            assert held and np.all(start.model.membership(np.array(held)) == 1)
        else:
            assert default_kinds[key] == alone[key] == kind, key
    assert default.goal_.term(CRITERION, "hue").concept_id == GoalLearner(library=library).fit(
        make_demonstrations("T3", seed=6)[:2], task="T3").goal_.term(CRITERION, "hue").concept_id


def test_placement_answers_are_examples_of_the_expectations():
    where = _slot(EXPECTATION, "location", [("left", CONCEPT, _box([0.4, 0.2], 0.1), 0.6),
                                            ("left corner", CONCEPT, _box([0.45, 0.25], 0.03), 0.4)])
    space = HypothesisSpace([where], answer_noise=EPS)
    spot = Question(PLACEMENT, "o", role=EXPECTATION, values={"location": [0.35, 0.15]}, spot=(0.35, 0.15))
    assert space.p_true(spot) == pytest.approx(0.6)
    assert space.answered(spot, YES).most_probable() == [0]
    assert space.answered(spot, NO).most_probable() == [1]
    assert "here (x 0.35 m, y +0.15 m)" in spot.text


def test_done_makes_the_object_an_example_of_hE_and_of_the_criteria_the_task_does_not_change():
    width = _slot(CRITERION, "width", [("wide", CONCEPT, _box(0.05, 0.03), 0.7),
                                       ("narrow", CONCEPT, _box(0.02, 0.005), 0.3)])
    start = _slot(CRITERION, "location", [("left", CONCEPT, _box([0.1, 0.1], 0.05), 0.5),
                                          ("right", CONCEPT, _box([0.1, -0.3], 0.05), 0.5)])
    end = _slot(EXPECTATION, "location", [("target corner", CONCEPT, _box([0.5, 0.3], 0.05), 0.6),
                                          ("target", CONCEPT, _box([0.3, 0.2], 0.3), 0.4)])
    space = HypothesisSpace([width, start, end], answer_noise=EPS)
    # The 6 cm object lies at (0.1, 0.1): "wide" and "left" hold it, so does hE's "target".
    # A plain "no" (it need not be moved) blames hC's width or place, or credits hE's target:
    after_no = space.answered(OBJECT, NO).marginals()
    assert after_no[0][0] < 0.7 and after_no[1][0] < 0.5
    done = space.answered(OBJECT, DONE).marginals()
    # "It is one of them, already where it must be": an example of the width,
    # 0.7 * 0.99 / (0.7 * 0.99 + 0.3 * 0.01) = 0.99569, and of hE, 0.4 * 0.99 / (0.4 * 0.99 +
    # 0.6 * 0.01) = 0.98507; where it started is not where it is, so hC's place learns nothing.
    assert done[0][0] == pytest.approx(0.99569, abs=1e-5)
    assert done[1] == pytest.approx([0.5, 0.5])
    assert done[2][1] == pytest.approx(0.98507, abs=1e-5)
    # Only "should this one be moved too?" can be answered so.
    spot = Question(PLACEMENT, "o", role=EXPECTATION, values={"location": [0.35, 0.15]}, spot=(0.35, 0.15))
    with pytest.raises(ValueError, match="answers a label query only"):
        space.answered(spot, DONE)
    with pytest.raises(DataFormatError, match=r"answers\[0\].reply.*label query only"):
        read_replies([{"kind": "placement", "subject": "b1", "role": "expectation", "spot": [0.3, 0.1],
                       "reply": "done"}])


def test_answers_beyond_every_candidate_grow_the_fitted_ones_and_two_that_agree_decide(library):
    demos = make_demonstrations("T3", seed=6)
    asker = AskingLearner(GoalLearner(library=library)).fit(demos[:2], task="T3")
    shelf = asker.goal_.term(EXPECTATION, "shelf_location")
    concept, region = shelf.concept_id, shelf.model
    assert concept is not None
    # Two green tea bags that lie on the shelf just beyond the concept's edge (1.2 and 0.8 cm
    # along its second axis), each answered "it is already there".
    teabag = next(b for b in demos[0].end.beliefs if b.truth == "green_teabag")

    def beyond(k: int, by: float) -> Question:
        values = dict(teabag.values)
        values["shelf_location"] = region.mean_ + (region.tau_[1] + by) * region.components_[1]
        return Question(LABEL, f"far{k}", values=values)

    spots = [beyond(0, 0.012), beyond(1, 0.008)]
    assert not region.membership(np.array([q.values["shelf_location"] for q in spots])).any()
    # One such answer: the concept, which does not hold it, and its extension grown to it
    # paid alike (the one for missing it, the other for having to grow), even.
    asker.tell(spots[0], DONE, by="test")
    ranked = {c.name: c.posterior for c in next(s for s in asker.selections_
                                                if s.role == EXPECTATION and s.percept == "shelf_location").candidates}
    extension = next(name for name in ranked if name.endswith(", extended") and name.startswith(shelf.label or concept))
    assert ranked[extension] == pytest.approx(0.5, abs=0.01) and ranked[shelf.label or concept] == pytest.approx(0.5, abs=0.01)
    # A second, inside the grown box: the extension holds both, and the goal's hE with it.
    exchange = asker.tell(spots[1], DONE, by="test")
    after = asker.goal_.term(EXPECTATION, "shelf_location")
    assert after.concept_id is None and after.model.membership(
        np.array([q.values["shelf_location"] for q in spots])).all()
    assert [(c.percept, c.after) for c in exchange.changes if c.role == EXPECTATION] == [("shelf_location", extension)]
    assert exchange.changes[0].posterior_after > 0.95


def test_bad_parameters_and_files_are_refused_with_the_value():
    with pytest.raises(ValueError, match="min_gain=-1"):
        AskingLearner(min_gain=-1).fit([])
    with pytest.raises(ValueError, match="budget=1.5"):
        AskingLearner(budget=1.5).fit([])
    with pytest.raises(ValueError, match="costs="):
        AskingLearner(costs={"label": 1.0}).fit([])
    with pytest.raises(ValueError, match="dependence='x'"):
        AskingLearner(dependence="x").fit([])
    with pytest.raises(ValueError, match="needs a GoalLearner with a library"):
        AskingLearner().fit(make_demonstrations("T1", n=2, teachers=1))
    with pytest.raises(ValueError, match="answer_noise=0.7"):
        HypothesisSpace([], answer_noise=0.7)
    with pytest.raises(DataFormatError, match=r"answers\[0\].reply"):
        read_replies([{"kind": "label", "subject": "b1", "reply": "maybe"}])
    assert read_replies({"answers": [{"kind": FEATURE, "subject": "colour", "reply": NO}]}) == [
        {"key": {"kind": FEATURE, "subject": "colour", "role": CRITERION}, "reply": NO}]
    assert EXTENSION != GENERAL  # the kinds the choice names stay distinct


def test_candidates_that_decide_alike_are_one_hypothesis_to_ask_about():
    from learning.questions import _merge_alike

    points = np.linspace(0.0, 0.2, 201)[:, None]
    # "marker or book" and "book or marker" are one region under two names; "wide" differs
    # from both on a third of the values seen.
    scored = [(CandidateScore("a", "marker or book", CONCEPT, math.log(0.4), 0.4, 1.0), _box(0.05, 0.03)),
              (CandidateScore("b", "wide", CONCEPT, math.log(0.35), 0.35, 1.0), _box(0.1, 0.05)),
              (CandidateScore("c", "book or marker", CONCEPT, math.log(0.25), 0.25, 1.0), _box(0.0501, 0.03))]
    merged = _merge_alike(scored, points, 0.02)
    assert [s.name for s, _ in merged] == ["marker or book", "wide"]
    assert math.exp(merged[0][0].log_score) == pytest.approx(0.65)
    assert math.exp(merged[1][0].log_score) == pytest.approx(0.35)
    # Kept apart (share 0), the three stay, and a question splitting the two names would look
    # as informative as one about "wide".
    assert len(_merge_alike(scored, points, 0.0)) == 3
    # An example a person gave in the sliver where the two names differ (8.005 cm: inside "book
    # or marker" only) keeps them apart: which one holds it is what the answer said.
    apart = _merge_alike(scored, points, 0.02, apart=np.array([[0.08005]]))
    assert [s.name for s, _ in apart] == ["marker or book", "wide", "book or marker"]
    assert [s.name for s, _ in _merge_alike(scored, points, 0.02, apart=np.array([[0.05]]))] == [
        "marker or book", "wide"]
    with pytest.raises(ValueError, match="same_share=1.5"):
        AskingLearner(GoalLearner(library=ConceptLibrary()), same_share=1.5)._validate_params()
