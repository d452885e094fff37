"""Questions that settle what a few demonstrations leave open (docs/learner.md, "Questions").

After two demonstrations that both moved markers from the shelf, "markers from the shelf"
and "anything from the shelf" explain them about equally: no prior settles it, a question
does. Three kinds, after Cakmak & Thomaz ("Designing robot learners that ask good
questions", HRI 2012):

- a **label query** on an object of the scene, "should this one be moved too?": yes when it
  is in hC and not yet in hE; "done" when it is one of the task's objects and already where
  it must be (a person says "it is already there", and a plain "no" would blame a criterion);
- a **placement query**, "would it be done if I put it here?": yes when the object's values
  there are in hE;
- a **feature query**, "does the colour matter?" (a feature is one or more percepts: the
  shape is width, height, corners and area): no when each of its percepts is modelled by
  the percept's general concept ("any colour").

The hypotheses are the learner's (`GoalLearner`): per percept and role ("slot") a ranked
list of candidates (grounded concepts, extensions, the general concept, a new model), each
with its log score on the demonstrations. A joint hypothesis h picks one candidate per
slot; under h a question's true answer is a(h) in {yes, no}, of the form

    a(h) = AND_{s in P} [v_s in h_s]  and not  AND_{s in N} [v_s in h_s]

(label: P the criteria, N the expectations, at the object's values now; placement: P the
expectations, at the values it would have there; feature: N the feature's percepts, "in"
meaning "is the general concept"). A person answers wrongly with the answer noise
epsilon (the learner's outlier share rho by default).

**Choosing.** A question is worth the information its answer is expected to give about the
joint hypothesis, per a person's effort:

    value = [H_b(P(yes)) - H_b(epsilon)] / cost,   P(yes) = epsilon + (1 - 2 epsilon) P(a(h) = yes)

nats, largest where the answer is least predictable (`choose_by="error"`: the wrong decisions
the answer is expected to correct instead: the goal decides, for every object of the scene it
is asked in and of the demonstrations' scenes, whether hC selects it and hE holds it, and for
every placement spot whether hE would hold it there; R, the sum of the chances that those
decisions are wrong under the posterior, and value = [R - P(yes) R(yes) - P(no) R(no)] / cost.
It counts objects, and the place decides most of them: a question about a place the
posterior doubts by a few per cent outweighs one about a kind it doubts by half, where the
held-out score weighs the few objects of the task's work; docs/learner.md, "Questions").

The slots are independent here (each weighs its candidates by the learner's scores, in hC
the best joint that takes them); the percepts of one feature are not (the kind decides
width, height, area and corners alike), and the product of their chances would say that
"shape does not matter" or "a book counts too" is all but impossible after two markers, each
percept having counted the same two objects. So the
chance that all of a feature's terms hold is the least of theirs (the Frechet bound; features
independent, each percept's chance its marginal); a frame group's (one place in several
frames, at most one not "any") is exactly 1 - sum(1 - p). `DEFAULT_COSTS`: feature queries are
the cheapest; the most valuable question of the pool not asked before is asked, until none
gains more than `min_gain` nats or the budget is spent.

**Updating.** An answer is evidence about the slots, as the demonstrations are, with the
answer noise in place of the outlier share and no size-principle factor (the robot chose
what to ask about: weak sampling):

- a statement about each term is applied to each slot's candidates: a "yes" label makes the
  object an example of each criterion (log(1 - epsilon) for a candidate that holds it, log
  epsilon for one that does not) and its values a start value of each expectation (charged
  log epsilon when held); a "yes" placement is an example of each expectation; a "no"
  feature answer says that each of its percepts is the general concept; a "done" label makes
  the object an example of each expectation and of each criterion on a percept the task does
  not change (where it started is not where it is: a criterion on a percept that hE models
  learns nothing from it);
- a statement that some term fails ("no" label, "no" placement, "yes, it matters") is the
  joint's: P(answer | h) over joint hypotheses, kept exactly as bits of a state that each
  slot's candidates AND into (an answer's factor is a function of the state), summed or
  maximised slot by slot; beyond `MAX_COUPLED_BITS` bits they are folded into the slots'
  marginals;
- the candidates fitted to the values (a concept's extension, the new model) are fitted
  again after each answer with the examples the answers gave, and every answer weighed
  again on them (`refitted`): a family that had to grow for an answer pays for it what a
  fixed region pays for missing it, so two answers beyond a concept that agree decide for
  its extension.

A "done" refines a "no": the information it brings is at least that of the yes/no answer
(the binary answer is a function of it), so a question's gain is counted on yes against
not-yes, a lower bound on what it is worth.

The goal is the most probable joint hypothesis (the learner's own choice when no question
was answered). A chosen concept is refined by the answered examples it holds, as by the
demonstrations' values; an extension or a new model holds them all; an example a chosen
concept does not hold is, by that choice, one of the wrong answers the noise allows.
"""

import dataclasses
import math
import numbers
import types
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from learning.choice import CONCEPT, EXTENSION, GENERAL, NEW, Universe, canonical
from learning.demonstration import DemonstrationAnalysis
from learning.goal import CRITERION, EXPECTATION, ROLES, GoalTerm, TaskGoal
from learning.learner import CandidateScore, GoalLearner, Selection
from learning.model import PerceptModel
from perception.files import DataFormatError, check_keys, check_str
from perception.state import Demonstration

FloatArray = npt.NDArray[np.float64]

LABEL, PLACEMENT, FEATURE = "label", "placement", "feature"
QUESTION_KINDS = (LABEL, PLACEMENT, FEATURE)
YES, NO, DONE, SKIP = "yes", "no", "done", "skip"
# How the percepts' chances combine in a question's predicted answer: a feature's percepts
# fully dependent ("features", what questions are chosen by), or all independent, as the
# learner's model has them ("independent").
FEATURES, INDEPENDENT = "features", "independent"
DEPENDENCES = (FEATURES, INDEPENDENT)
REPLIES = (YES, NO, DONE, SKIP)
# What a question is chosen by: the information gain about the joint hypothesis, or the
# expected drop in the goal's wrong decisions.
ERROR, GAIN = "error", "gain"
CHOICES = (ERROR, GAIN)
# A person's effort per kind of question, relative: feature queries are the cheapest to
# answer (Cakmak & Thomaz 2012's user study), a placement asks them to picture the object
# at a marked spot. A question's value is its information gain over its cost. The ratios
# are a choice (docs/learner.md, "Questions", shows what another gave).
DEFAULT_COSTS: Mapping[str, float] = types.MappingProxyType({FEATURE: 1.0, LABEL: 1.25, PLACEMENT: 1.5})
# What a person is asked about, by the base percepts it covers; a percept in none is a
# feature of its own.
DEFAULT_FEATURES: Mapping[str, tuple[str, ...]] = types.MappingProxyType({
    "colour": ("hue",),
    "shape": ("width", "height", "corners", "area"),
    "location": ("location", "shelf_location"),
})
# States of 2^14 per percept and candidate keep a choice among ~20 questions under 0.1 s.
MAX_COUPLED_BITS = 14
# Scores are compared to 1e-9 nats, as the learner compares them.
_DECIMALS = 9


def _binary_entropy(p: float) -> float:
    """H_b(p) in nats."""
    if p <= 0.0 or p >= 1.0:
        return 0.0
    return -(p * math.log(p) + (1.0 - p) * math.log1p(-p))


@dataclasses.dataclass(frozen=True, eq=False)
class Question:
    """One question the robot can ask.

    Attributes:
        kind: "label", "placement" or "feature".
        subject: the object's belief id (label, placement) or the feature's name.
        role: the role whose percepts a feature query is about; "criterion" for a label
            query, "expectation" for a placement query.
        values: label: the object's percept values now; placement: the values it would
            have at the spot (the expectations' percepts); feature: none.
        percepts: a feature query's percepts.
        label: how the object is named to a person ("the object marked in the image").
        spot: a placement's (x, y) on the table plane (robot frame, m), for people.
    """

    kind: str
    subject: str
    role: str = CRITERION
    values: Mapping[str, FloatArray] = dataclasses.field(default_factory=dict)
    percepts: tuple[str, ...] = ()
    label: str | None = None
    spot: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        if self.kind not in QUESTION_KINDS:
            raise ValueError(f"kind={self.kind!r} must be one of {QUESTION_KINDS}")
        if self.role not in ROLES:
            raise ValueError(f"role={self.role!r} must be one of {ROLES}")
        if self.kind == FEATURE and not self.percepts:
            raise ValueError(f"the feature query {self.subject!r} names no percepts")
        if self.kind != FEATURE and not self.values:
            raise ValueError(f"the {self.kind} query on {self.subject!r} has no percept values")
        frozen = {}
        for name, value in self.values.items():
            arr = np.array(value, dtype=np.float64).reshape(-1)
            arr.setflags(write=False)
            frozen[name] = arr
        object.__setattr__(self, "values", types.MappingProxyType(frozen))
        object.__setattr__(self, "percepts", tuple(self.percepts))
        if self.spot is not None:
            object.__setattr__(self, "spot", (float(self.spot[0]), float(self.spot[1])))

    @property
    def text(self) -> str:
        """The question as the robot puts it."""
        name = self.label or self.subject
        if self.kind == LABEL:
            return f"Should {name} be moved too?"
        if self.kind == PLACEMENT:
            where = "" if self.spot is None else f" (x {self.spot[0]:.2f} m, y {self.spot[1]:+.2f} m)"
            return f"Would it be done if I put {name} here{where}?"
        if self.role == EXPECTATION:
            return f"Does its {self.subject} at the end matter?"
        return f"Does the {self.subject} matter?"

    def key(self) -> dict[str, Any]:
        """What identifies the question in a file of answers (replayed answers are checked
        against it)."""
        out: dict[str, Any] = {"kind": self.kind, "subject": self.subject, "role": self.role}
        if self.spot is not None:
            out["spot"] = [round(self.spot[0], 4), round(self.spot[1], 4)]
        return out


@dataclasses.dataclass(frozen=True)
class ScoredQuestion:
    """A question with what it is worth now.

    Attributes:
        question: the question.
        gain: its expected information gain about the joint hypothesis (nats).
        p_yes: the probability of a "yes", answer noise included.
        cost: what it costs a person to answer.
        value: what the choice maximises, per cost: the gain, or the expected drop in wrong
            decisions (`AskingLearner(choose_by=...)`).
        error_drop: the expected drop in the goal's wrong decisions on the pool's objects and
            spots that the answer brings (None when not computed: chosen by the gain).
    """

    question: Question
    gain: float
    p_yes: float
    cost: float
    value: float
    error_drop: float | None = None

    @property
    def describe(self) -> str:
        """Its kind and worth, for people."""
        drop = "" if self.error_drop is None else f"expected to correct {self.error_drop:.2f} wrong decisions, "
        return f"{self.question.kind} query, {drop}gain {self.gain:.2f} nats, P(yes) {self.p_yes:.2f}"


@dataclasses.dataclass(frozen=True)
class Change:
    """One percept and role whose chosen model an answer changed (or whose posterior moved).

    Attributes:
        role, percept: the term.
        before, after: the chosen candidate's name before and after the answer.
        posterior_before: the posterior of `before`, before the answer.
        posterior_after: the posterior of `after`, after it.
    """

    role: str
    percept: str
    before: str
    after: str
    posterior_before: float
    posterior_after: float

    @property
    def describe(self) -> str:
        if self.before == self.after:
            return (f"{self.role} {self.percept}: {self.after!r} {self.posterior_before:.2f} -> "
                    f"{self.posterior_after:.2f}")
        return (f"{self.role} {self.percept}: {self.before!r} ({self.posterior_before:.2f}) -> {self.after!r} "
                f"({self.posterior_after:.2f})")


@dataclasses.dataclass(frozen=True)
class Exchange:
    """A question asked, its answer and what it changed.

    Attributes:
        question: the question, with its gain and cost when it was asked.
        reply: "yes", "no", "done" (a label's object is already where it must be) or "skip".
        by: who answered ("teacher", "terminal", "replay: FILE", ...).
        changes: the terms whose choice changed, and those whose chosen posterior moved by
            more than 0.05.
    """

    question: ScoredQuestion
    reply: str
    by: str
    changes: tuple[Change, ...]

    def to_json(self) -> dict[str, Any]:
        q = self.question
        return {
            **q.question.key(),
            "text": q.question.text,
            "reply": self.reply,
            "by": self.by,
            "gain": round(q.gain, 6),
            "error_drop": None if q.error_drop is None else round(q.error_drop, 6),
            "p_yes": round(q.p_yes, 6),
            "cost": q.cost,
            "changes": [dataclasses.asdict(c) for c in self.changes],
        }


def read_replies(data: Any, *, where: str = "answers") -> list[dict[str, Any]]:
    """The recorded answers of a file (a list, or {"answers": [...]}), each checked: its
    question's key and a reply.

    Raises:
        DataFormatError: naming the entry and what is wrong with it.
    """
    if isinstance(data, dict) and "answers" in data:
        data = data["answers"]
        where = f"{where}.answers"
    if not isinstance(data, list):
        raise DataFormatError(where, f"expected a list of answers, got {type(data).__name__}")
    out = []
    for i, item in enumerate(data):
        at = f"{where}[{i}]"
        check_keys(item, at, required=("kind", "subject", "reply"),
                   optional=("role", "spot", "text", "by", "gain", "error_drop", "p_yes", "cost", "changes"))
        kind = check_str(item["kind"], f"{at}.kind")
        if kind not in QUESTION_KINDS:
            raise DataFormatError(f"{at}.kind", f"expected one of {QUESTION_KINDS}, got {kind!r}")
        reply = check_str(item["reply"], f"{at}.reply")
        if reply not in REPLIES:
            raise DataFormatError(f"{at}.reply", f"expected one of {REPLIES}, got {reply!r}")
        if reply == DONE and kind != LABEL:
            raise DataFormatError(f"{at}.reply", f"'done' answers a label query only, not a {kind} query")
        role = item.get("role", CRITERION)
        if role not in ROLES:
            raise DataFormatError(f"{at}.role", f"expected one of {ROLES}, got {role!r}")
        spot = item.get("spot")
        if spot is not None and (not isinstance(spot, list) or len(spot) != 2
                                 or not all(isinstance(v, numbers.Real) and not isinstance(v, bool) for v in spot)):
            raise DataFormatError(f"{at}.spot", f"expected [x, y], got {spot!r:.60}")
        key = {"kind": kind, "subject": check_str(item["subject"], f"{at}.subject"), "role": role}
        if spot is not None:
            key["spot"] = [round(float(spot[0]), 4), round(float(spot[1]), 4)]
        out.append({"key": key, "reply": reply})
    return out


@dataclasses.dataclass(frozen=True, eq=False)
class Slot:
    """One percept and role of the goal with its candidate models: a factor of the joint
    hypothesis.

    Attributes:
        role, percept: which term.
        candidates: the learner's ranked candidates (`Selection.candidates`), best first.
        models: each candidate's region, as it was scored.
        values: the demonstration values it was chosen on (a chosen concept is refined by
            them, as the learner does).
        eps: the percept's noise threshold.
    """

    role: str
    percept: str
    candidates: tuple[CandidateScore, ...]
    models: tuple[PerceptModel, ...]
    values: FloatArray
    eps: float

    def __post_init__(self) -> None:
        if len(self.candidates) != len(self.models) or not self.candidates:
            raise ValueError(f"slot {self.role}:{self.percept} needs one model per candidate, and a candidate")

    @property
    def log_scores(self) -> FloatArray:
        return np.array([c.log_score for c in self.candidates], dtype=np.float64)

    @property
    def universal(self) -> npt.NDArray[np.bool_]:
        """Which candidates say the percept does not matter: the general concept."""
        return np.array([c.kind == GENERAL for c in self.candidates], dtype=bool)

    def holds(self, value: npt.ArrayLike) -> npt.NDArray[np.bool_]:
        """Which candidates' regions hold `value`."""
        v = np.asarray(value, dtype=np.float64).reshape(1, -1)
        return np.array([bool(m.membership(v)[0]) for m in self.models], dtype=bool)


@dataclasses.dataclass(frozen=True)
class _Part:
    """An AND over slots: for each slot, which of its candidates make the bit true."""

    bits: tuple[tuple[int, tuple[bool, ...]], ...]


@dataclasses.dataclass(frozen=True)
class _Evidence:
    """a(h) = AND(positive) and not AND(negative); `negative` None: no such part.
    `yes`: the reply (None for a question not answered yet). `weights`: for a factor of
    the prior rather than an answer, its log weight when a(h) holds and when not."""

    positive: _Part
    negative: _Part | None
    yes: bool | None
    weights: tuple[float, float] | None = None


def _simplify(part: _Part | None) -> tuple[_Part | None, bool | None]:
    """The part without slots whose candidates all make the bit true, and its value when it
    is constant (True: every slot dropped; False: a slot no candidate makes true)."""
    if part is None:
        return None, None
    kept = []
    for s, bits in part.bits:
        if not any(bits):
            return None, False
        if not all(bits):
            kept.append((s, bits))
    if not kept:
        return None, True
    return _Part(tuple(kept)), None


# The log weight of a joint hypothesis that models one place in two frames at once: none.
_EXCLUDED = -1e4


def _frame_factors(slots: Sequence[Slot], members: Sequence[int], everywhere: float) -> list[_Evidence]:
    """The prior of a frame group (`GoalLearner`'s frame_groups) as factors of the joint:
    at most one of its slots holds an informative candidate, and "any" in all of them
    weighs exp(everywhere). Each slot's candidates weigh their own score, the general
    concept 0 (the quantity is modelled in another frame)."""
    def informative(i: int) -> tuple[int, tuple[bool, ...]]:
        return i, tuple(not u for u in slots[i].universal)

    factors = [_Evidence(_Part((informative(a), informative(b))), None, None, (_EXCLUDED, 0.0))
               for k, a in enumerate(members) for b in members[k + 1:]]
    anywhere = _Part(tuple((i, tuple(bool(u) for u in slots[i].universal)) for i in members))
    factors.append(_Evidence(anywhere, None, None, (float(everywhere), 0.0)))
    return factors


class HypothesisSpace:
    """The posterior over joint hypotheses (one candidate per slot) given the learner's
    scores and the answers so far. Immutable: `answered` returns a new one.

    Args:
        slots: the goal's percepts and roles, each with its candidates.
        answer_noise: epsilon, the chance that a person answers wrongly.
    """

    def __init__(self, slots: Sequence[Slot], *, answer_noise: float,
                 features: Mapping[str, Sequence[str]] | None = None,
                 frame_groups: Sequence[tuple[Sequence[int], float]] = ()) -> None:
        if not (isinstance(answer_noise, numbers.Real) and 0.0 < answer_noise < 0.5):
            raise ValueError(f"answer_noise={answer_noise!r} must be a number in (0, 0.5)")
        self.slots = tuple(slots)
        self.features = {k: tuple(v) for k, v in (DEFAULT_FEATURES if features is None else features).items()}
        self.answer_noise = float(answer_noise)
        # Per slot: log weights of its candidates (the learner's scores times the answers
        # that depend on that slot alone).
        self._log_prior = [s.log_scores.copy() for s in self.slots]
        self._coupled: list[_Evidence] = []
        self.frame_groups = tuple(tuple(members) for members, _ in frame_groups)
        for members, everywhere in frame_groups:
            self._coupled += _frame_factors(self.slots, members, everywhere)
        self._marginals: list[FloatArray] | None = None

    def _copy(self) -> "HypothesisSpace":
        new = HypothesisSpace.__new__(HypothesisSpace)
        new.slots, new.answer_noise, new.features = self.slots, self.answer_noise, self.features
        new.frame_groups = self.frame_groups
        new._log_prior = [lp.copy() for lp in self._log_prior]
        new._coupled = list(self._coupled)
        new._marginals = None
        return new

    # --- Questions as evidence.

    def _index(self, role: str, percept: str) -> int | None:
        return next((i for i, s in enumerate(self.slots) if s.role == role and s.percept == percept), None)

    def _evidence(self, question: Question, yes: bool | None) -> _Evidence:
        def part(role: str, values: Mapping[str, FloatArray]) -> _Part:
            bits = []
            for i, slot in enumerate(self.slots):
                if slot.role == role and slot.percept in values:
                    bits.append((i, tuple(slot.holds(values[slot.percept]))))
            return _Part(tuple(bits))

        if question.kind == LABEL:
            return _Evidence(part(CRITERION, question.values), part(EXPECTATION, question.values), yes)
        if question.kind == PLACEMENT:
            return _Evidence(part(EXPECTATION, question.values), None, yes)
        bits = tuple((i, tuple(s.universal)) for i, s in enumerate(self.slots)
                     if s.role == question.role and s.percept in question.percepts)
        return _Evidence(_Part(()), _Part(bits), yes)

    def _reduce(self, ev: _Evidence) -> tuple[str, Any]:
        """("constant", value), ("slot", (index, a per candidate)) or ("coupled", evidence)."""
        pos, pos_value = _simplify(ev.positive)
        neg, neg_value = _simplify(ev.negative)
        if pos_value is False or neg_value is True:
            return "constant", False
        if pos is None and neg is None:
            return "constant", True  # P all true and N absent or constantly false
        slots = {s for s, _ in (pos.bits if pos else ())} | {s for s, _ in (neg.bits if neg else ())}
        if len(slots) == 1:
            (s,) = slots
            k = len(self.slots[s].candidates)
            a = np.ones(k, dtype=bool)
            if pos is not None:
                a &= np.array(pos.bits[0][1], dtype=bool)
            if neg is not None:
                a &= ~np.array(neg.bits[0][1], dtype=bool)
            return "slot", (s, a)
        return "coupled", _Evidence(pos if pos is not None else _Part(()), neg, ev.yes)

    def answered(self, question: Question, reply: str) -> "HypothesisSpace":
        """The posterior after `reply` to `question` ("skip" changes nothing)."""
        if reply not in REPLIES:
            raise ValueError(f"reply={reply!r} must be one of {REPLIES}")
        if reply == DONE and question.kind != LABEL:
            raise ValueError(f"reply={reply!r} answers a label query only, not a {question.kind} query")
        new = self._copy()
        if reply == SKIP:
            return new
        done = reply == DONE
        yes = reply in (YES, DONE)
        eps = self.answer_noise
        hit, miss = math.log1p(-eps), math.log(eps)
        if yes != (question.kind == FEATURE):
            # A statement about each term: a "no" feature answer says that none of its
            # percepts matters, a "yes" label makes the object an example of each criterion
            # and a start value of each expectation, a "yes" placement an example of each
            # expectation, a "done" label an example of each expectation and of each
            # criterion on a percept the task does not change (where it started is not where
            # it lies). Each term weighs its candidates by it, as by a demonstration's value,
            # with the answer noise in place of the outlier share.
            moved = self.changed_percepts if done else frozenset()
            for s, slot in enumerate(new.slots):
                if question.kind == FEATURE:
                    if slot.role == question.role and slot.percept in question.percepts:
                        a = ~slot.universal  # "no": the general concept
                    else:
                        continue
                elif (slot.percept not in question.values or (question.kind == PLACEMENT and slot.role != EXPECTATION)
                      or (slot.role == CRITERION and slot.percept in moved)):
                    continue
                else:
                    held = slot.holds(question.values[slot.percept])
                    # A "yes" label's object is not done yet: an expectation holding it is charged.
                    a = ~held if (question.kind == LABEL and slot.role == EXPECTATION and not done) else held
                new._log_prior[s] = new._log_prior[s] + np.where(a == yes, hit, miss)
            return new
        # A "no" to a label or placement query (some term rejects it), a "yes" to a feature
        # query (some of its percepts matters): which term is for the joint posterior to say.
        kind, what = new._reduce(new._evidence(question, yes))
        if kind == "slot":
            s, a = what
            new._log_prior[s] = new._log_prior[s] + np.where(a == yes, math.log1p(-eps), math.log(eps))
        elif kind == "coupled":
            new._coupled.append(what)
            if sum(new._bit_count(e) for e in new._coupled) > MAX_COUPLED_BITS:
                new._fold()
        return new

    @staticmethod
    def _bit_count(ev: _Evidence) -> int:
        return int(bool(ev.positive.bits)) + int(ev.negative is not None)

    def _fold(self) -> None:
        """Beyond MAX_COUPLED_BITS: the marginals given every answer become the slots' own
        weights, and the coupled answers are dropped (assumed-density filtering: the
        posterior is replaced by the product of its marginals)."""
        self._log_prior = [np.log(np.maximum(m, 1e-300)) for m in self.marginals()]
        self._coupled = [e for e in self._coupled if e.weights is not None]

    # --- The state machinery: AND of bits, percept by percept.

    def _layout(self, extra: Sequence[_Evidence] = ()) -> tuple[list[_Evidence], list[tuple[int | None, int | None]]]:
        evidence = list(self._coupled) + list(extra)
        bits: list[tuple[int | None, int | None]] = []
        nbit = 0
        for ev in evidence:
            pb = nb = None
            if ev.positive.bits:
                pb, nbit = nbit, nbit + 1
            if ev.negative is not None:
                nb, nbit = nbit, nbit + 1
            bits.append((pb, nb))
        return evidence, bits

    def _masks(self, evidence: Sequence[_Evidence], bits: Sequence[tuple[int | None, int | None]], nbit: int) -> list[npt.NDArray[np.int64]]:
        """Per slot: per candidate, the state bits it leaves set (all ones, with the bits of
        the parts it falsifies cleared)."""
        full = (1 << nbit) - 1
        masks = [np.full(len(s.candidates), full, dtype=np.int64) for s in self.slots]
        for ev, (pb, nb) in zip(evidence, bits):
            for part, b in ((ev.positive, pb), (ev.negative, nb)):
                if part is None or b is None:
                    continue
                for s, truth in part.bits:
                    masks[s] = np.where(np.array(truth, dtype=bool), masks[s], masks[s] & ~(1 << b))
        return masks

    @staticmethod
    def _truth(bits: Sequence[tuple[int | None, int | None]], states: npt.NDArray[np.int64]) -> list[npt.NDArray[np.bool_]]:
        """a(state) of each evidence."""
        out = []
        for pb, nb in bits:
            a = np.ones(len(states), dtype=bool) if pb is None else ((states >> pb) & 1).astype(bool)
            if nb is not None:
                a &= ~((states >> nb) & 1).astype(bool)
            out.append(a)
        return out

    def _log_likelihood(self, evidence: Sequence[_Evidence], bits: Sequence[tuple[int | None, int | None]],
                        nbit: int) -> FloatArray:
        states = np.arange(1 << nbit, dtype=np.int64)
        eps = self.answer_noise
        total = np.zeros(len(states))
        for ev, a in zip(evidence, self._truth(bits, states)):
            if ev.weights is not None:
                total += np.where(a, ev.weights[0], ev.weights[1])
            elif ev.yes is not None:
                total += np.where(a == ev.yes, math.log1p(-eps), math.log(eps))
        return total

    def _distribution(self, masks: Sequence[npt.NDArray[np.int64]], nbit: int, skip: int | None = None) -> FloatArray:
        """The prior distribution over states (normalised), the slots' candidates ANDing
        their masks in; `skip` leaves one slot out."""
        size = 1 << nbit
        dist = np.zeros(size)
        dist[size - 1] = 1.0
        for s, lp in enumerate(self._log_prior):
            if s == skip:
                continue
            w = np.exp(lp - np.max(lp))
            new = np.zeros(size)
            for c, wc in enumerate(w):
                if wc > 0.0:
                    new += np.bincount(np.arange(size) & masks[s][c], weights=dist * wc, minlength=size)
            dist = new / new.sum()
        return dist

    # --- What the posterior says.

    @property
    def changed_percepts(self) -> frozenset[str]:
        """The percepts the task changes: those hE models."""
        return frozenset(slot.percept for slot in self.slots if slot.role == EXPECTATION)

    def marginals(self) -> list[FloatArray]:
        """P(slot s takes candidate c | demonstrations, answers), per slot."""
        evidence, bits = self._layout()
        nbit = sum((pb is not None) + (nb is not None) for pb, nb in bits)
        out = []
        if nbit == 0:
            for lp in self._log_prior:
                w = np.exp(lp - np.max(lp))
                out.append(w / w.sum())
            return out
        masks = self._masks(evidence, bits, nbit)
        like = np.exp(self._log_likelihood(evidence, bits, nbit))
        for s, lp in enumerate(self._log_prior):
            rest = self._distribution(masks, nbit, skip=s)
            w = np.exp(lp - np.max(lp))
            score = np.array([wc * float(np.sum(rest * like[np.arange(1 << nbit) & masks[s][c]]))
                              for c, wc in enumerate(w)])
            out.append(score / score.sum())
        return out

    def p_true(self, question: Question, *, dependence: str = FEATURES) -> float:
        """P(a(h) = 1 | demonstrations, answers): the chance the true answer is "yes".

        dependence="independent": under the learner's model, every percept and role
        independent (exactly, the coupled answers included). dependence="features" (the
        default, what questions are chosen by): the percepts of one feature (width, height,
        corners and area: the shape) depend on each other completely, so the chance that
        all of a feature's terms hold is the least of theirs, not their product (the
        Frechet bound; features independent, each percept's chance its marginal).
        """
        if dependence == INDEPENDENT:
            return self._p_true_exact(question)
        if dependence != FEATURES:
            raise ValueError(f"dependence={dependence!r} must be one of {DEPENDENCES}")
        marginals = self._cached_marginals()

        def all_hold(role: str, values: Mapping[str, FloatArray]) -> float:
            return self.all_of({i: float(np.sum(m[slot.holds(values[slot.percept])]))
                                for i, (slot, m) in enumerate(zip(self.slots, marginals))
                                if slot.role == role and slot.percept in values})

        if question.kind == LABEL:
            return all_hold(CRITERION, question.values) * (1.0 - all_hold(EXPECTATION, question.values))
        if question.kind == PLACEMENT:
            return all_hold(EXPECTATION, question.values)
        general = {i: float(np.sum(m[slot.universal])) for i, (slot, m) in enumerate(zip(self.slots, marginals))
                   if slot.role == question.role and slot.percept in question.percepts}
        return 1.0 - (self.all_of(general) if general else 0.0)

    def all_of(self, chances: Mapping[int, float]) -> float:
        """The chance that events of the slots of `chances` (slot index -> its chance) all
        happen: the least of them within a feature (its percepts depend on each other
        completely), features independent; the slots of a frame group are one place in
        several frames, at most one of them not "any", so their events' complements are
        disjoint and theirs is exactly 1 - sum(1 - p)."""
        least: dict[str, float] = {}
        grouped = {i: g for g in self.frame_groups for i in g}
        done: set[int] = set()
        for i, p in chances.items():
            if i in done:
                continue
            if i in grouped:
                members = [j for j in grouped[i] if j in chances]
                done.update(members)
                p = max(0.0, 1.0 - sum(1.0 - chances[j] for j in members))
            feature = self._feature_of(self.slots[i].percept)
            least[feature] = min(least.get(feature, 1.0), p)
        return float(np.prod(list(least.values()))) if least else 1.0

    def decision_risk(self, items: Sequence[tuple[str, Mapping[int, npt.NDArray[np.bool_]]]]) -> float:
        """The expected number of wrong decisions of the goal now (the most probable joint
        hypothesis) on `items`: each a role and, per slot of it, which candidates hold one
        object's (or spot's) values; a decision is whether every term of the role holds,
        wrong with the posterior chance that the truth says otherwise."""
        marginals = self._cached_marginals()
        choice = self.most_probable()
        risk = 0.0
        for _, holds in items:
            p = self.all_of({s: float(np.sum(marginals[s][h])) for s, h in holds.items()})
            decided = all(bool(h[choice[s]]) for s, h in holds.items())
            risk += (1.0 - p) if decided else p
        return risk

    def _feature_of(self, percept: str) -> str:
        return next((name for name, ps in self.features.items() if percept in ps), percept)

    def _p_true_exact(self, question: Question) -> float:
        evidence, bits = self._layout([self._evidence(question, None)])
        nbit = sum((pb is not None) + (nb is not None) for pb, nb in bits)
        masks = self._masks(evidence, bits, nbit)
        post = self._distribution(masks, nbit) * np.exp(self._log_likelihood(evidence, bits, nbit))
        post /= post.sum()
        a = self._truth(bits, np.arange(1 << nbit, dtype=np.int64))[-1]
        return float(np.clip(np.sum(post[a]), 0.0, 1.0))

    def p_yes(self, question: Question, *, dependence: str = FEATURES) -> float:
        """P(the answer is "yes"), the answer noise included."""
        eps = self.answer_noise
        return eps + (1.0 - 2.0 * eps) * self.p_true(question, dependence=dependence)

    def gain(self, question: Question, *, dependence: str = FEATURES) -> float:
        """Expected information gain about the joint hypothesis, nats:
        H_b(P(yes)) - H_b(epsilon) (H_b(epsilon): what a wrong answer leaves unknown)."""
        p = self.p_yes(question, dependence=dependence)
        return max(0.0, _binary_entropy(p) - _binary_entropy(self.answer_noise))

    def _cached_marginals(self) -> list[FloatArray]:
        if getattr(self, "_marginals", None) is None:
            self._marginals = self.marginals()
        return self._marginals

    def most_probable(self) -> list[int]:
        """The most probable joint hypothesis: a candidate index per slot. Of equally probable
        ones, the first in the learner's ranking, slot by slot (with no answers, this is the
        learner's own choice: its choice is each slot's first candidate)."""
        evidence, bits = self._layout()
        nbit = sum((pb is not None) + (nb is not None) for pb, nb in bits)
        rounded = [np.round(lp, _DECIMALS) for lp in self._log_prior]
        if nbit == 0:
            return [int(np.flatnonzero(lp >= lp.max() - 1e-9)[0]) for lp in rounded]
        size = 1 << nbit
        masks = self._masks(evidence, bits, nbit)
        states = np.arange(size, dtype=np.int64)
        # best[s][state]: the best the slots from s on can add from `state` (the answers'
        # factors at the end); then forward, the first candidate of each slot that keeps it.
        best = [np.zeros(size)] * len(self.slots) + [self._log_likelihood(evidence, bits, nbit)]
        for k in range(len(self.slots) - 1, -1, -1):
            best[k] = np.max([lc + best[k + 1][states & masks[k][c]] for c, lc in enumerate(rounded[k])], axis=0)
        choice, state = [], size - 1
        for k, lp in enumerate(rounded):
            reach = [lc + best[k + 1][state & masks[k][c]] for c, lc in enumerate(lp)]
            c = next(c for c, v in enumerate(reach) if v >= best[k][state] - 1e-9)
            choice.append(c)
            state &= int(masks[k][c])
        return choice


def _merge_alike(
    scored: Sequence[tuple[CandidateScore, PerceptModel]], points: FloatArray, share: float, *,
    into_first: bool = False, apart: FloatArray | None = None,
) -> list[tuple[CandidateScore, PerceptModel]]:
    """The ranked candidates with each one that decides at most `share` of the values seen
    (`points`) otherwise than a better-ranked one folded into that one: one hypothesis, the
    better one's region, their weights summed (log-sum-exp of the scores).

    Two names for one region ("marker or tea bag or book" and "tea bag or book or marker"),
    or a concept and its extension to a value just outside it, decide alike for all but a
    sliver of the objects the robot meets. Kept apart, their near-even split is the largest
    uncertainty there seems to be, and questions go to the sliver (docs/learner.md,
    "Questions"). The best-ranked candidate only gains weight, so it stays first.
    `into_first`: only into the first (the learner's choice), so that no other gains.
    `apart`: values (a person's examples) that two candidates must decide alike as well:
    once an answer fell in the sliver, which of the two holds it is what the answer said."""
    inside = [model.membership(points).astype(bool) for _, model in scored]
    held = [model.membership(apart).astype(bool) if apart is not None and len(apart) else np.zeros(0, dtype=bool)
            for _, model in scored]
    kept: list[int] = []
    log_score: dict[int, float] = {}
    for k, (score, _) in enumerate(scored):
        into = next((j for j in kept[:1 if into_first else None]
                     if np.mean(inside[j] != inside[k]) <= share and np.array_equal(held[j], held[k])), None)
        if into is None:
            kept.append(k)
            log_score[k] = score.log_score
        else:
            log_score[into] = float(np.logaddexp(log_score[into], score.log_score))
    return [(dataclasses.replace(scored[k][0], log_score=log_score[k]), scored[k][1]) for k in kept]


def pool_decisions(space: HypothesisSpace, pool: Sequence[Question]) -> list[tuple[str, dict[int, npt.NDArray[np.bool_]]]]:
    """The goal's decisions that a pool's objects and spots call for: for each object of a
    label query, hC and hE on its values; for each placement spot, hE on the values it would
    have there; each as the candidates of every slot that hold them."""
    items = []
    for q in pool:
        roles = (CRITERION, EXPECTATION) if q.kind == LABEL else (EXPECTATION,) if q.kind == PLACEMENT else ()
        for role in roles:
            holds = {i: slot.holds(q.values[slot.percept]) for i, slot in enumerate(space.slots)
                     if slot.role == role and slot.percept in q.values}
            if holds:
                items.append((role, holds))
    return items


def answered_examples(answers: Sequence[tuple[Question, str]], slots: Sequence[Slot]) -> dict[tuple[str, str], FloatArray]:
    """Per (role, percept), the values the answers said are examples of that term, in the
    order given: a "yes" label's for the criteria, a "yes" placement's for the expectations,
    a "done"'s for the expectations and for the criteria on percepts the task does not change
    (those hE does not model: where the object started is not where it lies)."""
    changed = {slot.percept for slot in slots if slot.role == EXPECTATION}
    out: dict[tuple[str, str], list[FloatArray]] = {}
    for q, r in answers:
        for slot in slots:
            kind = LABEL if slot.role == CRITERION else PLACEMENT
            done = slot.role == EXPECTATION or slot.percept not in changed
            if slot.percept in q.values and ((r == YES and q.kind == kind) or (r == DONE and q.kind == LABEL and done)):
                out.setdefault((slot.role, slot.percept), []).append(np.asarray(q.values[slot.percept], dtype=np.float64))
    return {k: np.vstack([v.reshape(1, -1) for v in vs]) for k, vs in out.items()}


def refitted(fitted: GoalLearner, given: Mapping[tuple[str, str], FloatArray], *, answer_noise: float) -> GoalLearner:
    """A copy of a fitted learner whose candidates are fitted again on its demonstrations
    with the examples `given` (per (role, percept)), each wrong with `answer_noise`.

    A candidate fitted to the values (a concept's extension, the new model) stands for a
    family: the region that grows to hold its examples. Fitted to the demonstrations alone,
    no candidate could hold an object a person then said is one of the task's (a blue book
    just beyond "left side of the table", answered "done"), and the answer would count
    against every informative region however often it came. Fitted again with the answers'
    examples, a family pays for each answer it had to grow for what a fixed region pays for
    one it does not hold (`GoalLearner._choose`): one such answer leaves a concept and its
    grown extension even, a second that the grown one holds decides for it."""
    again = fitted.clone()
    again._prepare()
    again.task_, again.table_, again.analyses_ = fitted.task_, fitted.table_, fitted.analyses_
    again.goal_, again.selections_ = again._fit_table(again.table_, given=given, answer_noise=answer_noise)
    return again


def learner_slots(
    fitted: GoalLearner, *, same_share: float, given: Mapping[tuple[str, str], FloatArray] | None = None,
) -> tuple[list[Slot], list[tuple[list[int], float]]]:
    """A fitted learner's candidates per selection, with the regions they were scored with,
    and its frame groups (slot indices, the score of "any" in all of them): a group's
    candidates weigh their own scores, its general concepts 0, and the group's factors
    (`_frame_factors`) make the joint the learner's. `given`: per (role, percept), the
    examples the answers gave, on which candidates that decide them differently are not
    one hypothesis (`_merge_alike`)."""
    table = fitted.table_
    own = {(g.role, p): (g, rows) for g in fitted._frame_choices for p, rows in g.own.items()}
    slots = []
    for sel in fitted.selections_:
        p = sel.percept
        X = canonical(np.asarray(table.start[p] if sel.role == CRITERION else table.end[p][table.changed[p]],
                                 dtype=np.float64))
        scored = fitted._scored[(sel.role, p)]
        if (sel.role, p) in own:
            # In the learner's order (its choice first), each with its own score.
            mine = {_identity(s): s.log_score for s, _ in own[(sel.role, p)][1]}
            scored = [(dataclasses.replace(s, log_score=0.0 if s.kind == GENERAL else mine[_identity(s)]), m)
                      for s, m in scored]
        if same_share > 0:
            # In a frame group only into the learner's choice: a fold elsewhere could move the
            # place into another frame than the learner's.
            universe = Universe.of(fitted._reference.get((sel.role, p)), X)
            scored = _merge_alike(scored, universe.points, same_share, into_first=(sel.role, p) in own,
                                  apart=(given or {}).get((sel.role, p)))
        slots.append(Slot(sel.role, p, tuple(s for s, _ in scored), tuple(m for _, m in scored), X,
                          fitted.percepts[p].eps))
    index = {(s.role, s.percept): i for i, s in enumerate(slots)}
    groups = [([index[(g.role, p)] for p in g.percepts], g.everywhere) for g in fitted._frame_choices]
    return slots, groups


def _identity(score: CandidateScore) -> tuple[str, str | None, str | None, str]:
    """What tells a percept's candidates apart: two concepts may share a name."""
    return score.kind, score.concept_id, score.extends, score.name


def _check_positive(name: str, value: object) -> None:
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not (math.isfinite(value) and value > 0):
        raise ValueError(f"{name}={value!r} must be a finite number > 0")


class AskingLearner:
    """A goal learner that asks: it learns from demonstrations (`GoalLearner`), then chooses
    questions from a pool by their information gain per cost and learns from the answers.

    Parameters:
        learner: the learner's parameters and library (default: GoalLearner(); it needs a
            library: without one there are no candidates to choose among).
        costs: kind -> a person's effort to answer (default `DEFAULT_COSTS`).
        min_gain: stop when no question gains more than this (nats).
        budget: ask at most this many questions.
        answer_noise: epsilon, the chance a person answers wrongly (default: the learner's
            outlier share rho).
        features: feature name -> the percepts it covers (default `DEFAULT_FEATURES`; a
            percept in none is asked about on its own).
        kinds: the kinds of question it may ask.
        dependence: how a question's predicted answer combines the percepts' chances:
            "features" (a feature's percepts fully dependent, features independent) or
            "independent" (every percept, as the learner's model has them).
        same_share: candidates of a percept and role that decide at most this share of the
            values seen otherwise than a better-ranked one are one hypothesis to ask about
            (`_merge_alike`; 0: every candidate its own).
        choose_by: "gain": the largest information gain about the joint hypothesis, per
            cost; "error": the question whose answer is expected to correct the most of the
            goal's decisions on the pool's objects and spots (expected error reduction), per
            cost.

    Attributes (after `fit`):
        learner_: the fitted GoalLearner (the demonstrations alone).
        space_: the HypothesisSpace with every answer so far.
        goal_: the goal now: the most probable joint hypothesis.
        selections_: per percept and role, the candidates with their posteriors now.
        exchanges_: the questions asked, their answers and what each changed.
        task_: the task's name.
    """

    def __init__(
        self,
        learner: GoalLearner | None = None,
        *,
        costs: Mapping[str, float] | None = None,
        min_gain: float = 0.02,
        budget: int = 3,
        answer_noise: float | None = None,
        features: Mapping[str, Sequence[str]] | None = None,
        kinds: Sequence[str] = QUESTION_KINDS,
        dependence: str = FEATURES,
        same_share: float = 0.02,
        choose_by: str = GAIN,
    ) -> None:
        self.choose_by = choose_by
        self.dependence = dependence
        self.same_share = same_share
        self.learner = learner
        self.costs = costs
        self.min_gain = min_gain
        self.budget = budget
        self.answer_noise = answer_noise
        self.features = features
        self.kinds = kinds

    def _validate_params(self) -> None:
        if self.learner is not None and not isinstance(self.learner, GoalLearner):
            raise ValueError(f"learner={self.learner!r} must be a GoalLearner or None")
        costs = DEFAULT_COSTS if self.costs is None else self.costs
        missing = [k for k in QUESTION_KINDS if k not in costs]
        unknown = [k for k in costs if k not in QUESTION_KINDS]
        if missing or unknown:
            raise ValueError(f"costs={dict(costs)!r} must give a cost for each of {QUESTION_KINDS} and nothing else")
        for kind, cost in costs.items():
            _check_positive(f"costs[{kind!r}]", cost)
        if isinstance(self.min_gain, bool) or not isinstance(self.min_gain, numbers.Real) or not (
            math.isfinite(self.min_gain) and self.min_gain >= 0
        ):
            raise ValueError(f"min_gain={self.min_gain!r} must be a finite number >= 0")
        if isinstance(self.budget, bool) or not isinstance(self.budget, int) or self.budget < 0:
            raise ValueError(f"budget={self.budget!r} must be an integer >= 0")
        if self.answer_noise is not None and not (
            isinstance(self.answer_noise, numbers.Real) and not isinstance(self.answer_noise, bool)
            and 0.0 < self.answer_noise < 0.5
        ):
            raise ValueError(f"answer_noise={self.answer_noise!r} must be a number in (0, 0.5), or None")
        if isinstance(self.same_share, bool) or not isinstance(self.same_share, numbers.Real) or not (
            0.0 <= self.same_share < 1.0
        ):
            raise ValueError(f"same_share={self.same_share!r} must be a number in [0, 1)")
        if self.choose_by not in CHOICES:
            raise ValueError(f"choose_by={self.choose_by!r} must be one of {CHOICES}")
        if self.dependence not in DEPENDENCES:
            raise ValueError(f"dependence={self.dependence!r} must be one of {DEPENDENCES}")
        bad = [k for k in self.kinds if k not in QUESTION_KINDS]
        if bad or not self.kinds:
            raise ValueError(f"kinds={tuple(self.kinds)!r} must name some of {QUESTION_KINDS}")
        if self.features is not None:
            for name, percepts in self.features.items():
                if not isinstance(name, str) or not name or isinstance(percepts, str) or not percepts:
                    raise ValueError(f"features[{name!r}]={percepts!r} must name a non-empty list of percepts")

    def fit(
        self, demonstrations: Sequence[Demonstration | DemonstrationAnalysis], *, task: str | None = None
    ) -> "AskingLearner":
        """Learn from the demonstrations; no question asked yet.

        Returns:
            self.

        Raises:
            NoUsableDemonstrationsError: every demonstration was rejected.
            ValueError: the learner has no library, or learns as the paper did.
        """
        self._validate_params()
        base = self.learner if self.learner is not None else GoalLearner()
        if base.library is None or base.paper:
            raise ValueError("an AskingLearner needs a GoalLearner with a library and paper=False: the questions "
                             "are about the choice among the library's concepts, the general concept and new models")
        self.learner_ = base.clone().fit(demonstrations, task=task)
        self.task_ = self.learner_.task_
        slots, groups = learner_slots(self.learner_, same_share=self.same_share)
        self.space_ = HypothesisSpace(slots, answer_noise=self._noise(), features=self.features, frame_groups=groups)
        self.exchanges_: list[Exchange] = []
        self._answers: list[tuple[Question, str]] = []
        # The objects of the demonstrations' scenes, as the label queries they could have
        # been: the goal's decisions on them count too, not only on the scene asked in
        # (whose few objects may leave a feature's answer nothing to decide).
        self._seen_questions = [
            Question(LABEL, f"seen:{k}", values=dict(b.values))
            for k, b in enumerate(b for a in self.learner_.analyses_ if a.accepted and a.demonstration is not None
                                  for state in (a.demonstration.start, a.demonstration.end) for b in state.beliefs)]
        self._seen = pool_decisions(self.space_, self._seen_questions)
        self._examples: dict[tuple[str, str], FloatArray] = {}
        self._refresh()
        return self

    def _rebuild(self) -> None:
        """The hypothesis space given every answer so far, in the order they came, its
        fitted candidates grown with the examples the answers gave (`refitted`)."""
        self._examples = answered_examples(self._answers, self.space_.slots)
        fitted = refitted(self.learner_, self._examples, answer_noise=self._noise()) if self._examples else self.learner_
        slots, groups = learner_slots(fitted, same_share=self.same_share, given=self._examples)
        space = HypothesisSpace(slots, answer_noise=self._noise(), features=self.features, frame_groups=groups)
        for q, r in self._answers:
            space = space.answered(q, r)
        self.space_ = space
        self._seen = pool_decisions(space, self._seen_questions)

    def _noise(self) -> float:
        base = self.learner if self.learner is not None else GoalLearner()
        return float(self.answer_noise if self.answer_noise is not None else base.outlier_share)

    def _check_fitted(self) -> None:
        if not hasattr(self, "space_"):
            raise RuntimeError("this AskingLearner is not fitted yet; call fit(demonstrations) first")

    # --- Questions.

    def feature_questions(self) -> list[Question]:
        """The feature queries there are: for each role, each feature with a percept whose
        candidates include the general concept."""
        self._check_fitted()
        features = dict(DEFAULT_FEATURES if self.features is None else self.features)
        covered = {p for ps in features.values() for p in ps}
        for slot in self.space_.slots:
            if slot.percept not in covered:
                features[slot.percept] = (slot.percept,)
        out = []
        for role in ROLES:
            for name, percepts in features.items():
                slots = [s for s in self.space_.slots if s.role == role and s.percept in percepts]
                if any(s.universal.any() for s in slots):
                    out.append(Question(FEATURE, name, role=role, percepts=tuple(s.percept for s in slots)))
        return out

    def expectation_regions(self, percept: str) -> list[tuple[PerceptModel, float]]:
        """The candidate regions of hE on `percept`, with their posteriors now (placements
        are sampled over their union); empty when hE has no such term."""
        self._check_fitted()
        marginals = self.space_.marginals()
        for slot, m in zip(self.space_.slots, marginals):
            if slot.role == EXPECTATION and slot.percept == percept:
                return [(model, float(p)) for model, p in zip(slot.models, m)]
        return []

    def score(self, pool: Sequence[Question]) -> list[ScoredQuestion]:
        """Every question of the pool (of the kinds allowed, not asked before) with its gain
        and value, the most valuable first (ties: the larger gain, then the pool's order)."""
        self._check_fitted()
        costs = DEFAULT_COSTS if self.costs is None else self.costs
        # A person asked once has answered: asking again would only test their patience.
        asked = [e.question.question.key() for e in self.exchanges_]
        items = pool_decisions(self.space_, pool) + self._seen if self.choose_by == ERROR else []
        risk = self.space_.decision_risk(items) if items else 0.0
        rows = []
        for k, q in enumerate(pool):
            if q.kind not in self.kinds or q.key() in asked:
                continue
            p_yes = self.space_.p_yes(q, dependence=self.dependence)
            gain = self.space_.gain(q, dependence=self.dependence)
            cost = float(costs[q.kind])
            drop = None
            if self.choose_by == ERROR:
                after = sum(p * self.space_.answered(q, reply).decision_risk(items)
                            for p, reply in ((p_yes, YES), (1.0 - p_yes, NO))) if items else 0.0
                drop = max(0.0, risk - after)
            value = (gain if drop is None else drop) / cost
            rows.append((k, ScoredQuestion(q, gain, p_yes, cost, value, drop)))
        rows.sort(key=lambda r: (-round(r[1].value, _DECIMALS), -round(r[1].gain, _DECIMALS), r[0]))
        return [r[1] for r in rows]

    def next_question(self, pool: Sequence[Question]) -> ScoredQuestion | None:
        """The question to ask now, or None: the budget is spent, or no question of the pool
        gains more than `min_gain`."""
        self._check_fitted()
        if len(self.exchanges_) >= self.budget:
            return None
        scored = self.score(pool)
        if not scored or scored[0].gain <= self.min_gain:
            return None
        return scored[0]

    def tell(self, question: Question | ScoredQuestion, reply: str, *, by: str = "") -> Exchange:
        """Learn from `reply` ("yes", "no", "done" or "skip") to `question`.

        Returns:
            The exchange, with what the answer changed (also appended to `exchanges_`).
        """
        self._check_fitted()
        if reply not in REPLIES:
            raise ValueError(f"reply={reply!r} must be one of {REPLIES}")
        if isinstance(question, Question):
            p_yes = self.space_.p_yes(question, dependence=self.dependence)
            gain = self.space_.gain(question, dependence=self.dependence)
            cost = float((DEFAULT_COSTS if self.costs is None else self.costs)[question.kind])
            question = ScoredQuestion(question, gain, p_yes, cost, gain / cost)
        # Before: each term's choice by name and posterior (the candidates may be refitted).
        before = [(slot.candidates[c].name, float(m[c]))
                  for slot, c, m in zip(self.space_.slots, self._choice_, self._marginals_)]
        self._answers.append((question.question, reply))
        self._rebuild()
        self._refresh()
        changes = []
        for slot, (name, pb), a, m in zip(self.space_.slots, before, self._choice_, self._marginals_):
            pa = float(m[a])
            if name != slot.candidates[a].name or abs(pa - pb) > 0.05:
                changes.append(Change(slot.role, slot.percept, name, slot.candidates[a].name, pb, pa))
        exchange = Exchange(question, reply, by, tuple(changes))
        self.exchanges_.append(exchange)
        return exchange

    # --- The goal now.

    def _refresh(self) -> None:
        self._choice_ = self.space_.most_probable()
        self._marginals_ = self.space_.marginals()
        criteria, expectations, selections = [], [], []
        for slot, c, post in zip(self.space_.slots, self._choice_, self._marginals_):
            term = self._term(slot, c)
            (criteria if slot.role == CRITERION else expectations).append(term)
            order = [c] + sorted((k for k in range(len(slot.candidates)) if k != c), key=lambda k: (-post[k], k))
            lp = self.space_._log_prior[self.space_.slots.index(slot)]
            cands = tuple(dataclasses.replace(slot.candidates[k], posterior=float(post[k]), log_score=float(lp[k]))
                          for k in order)
            best = slot.candidates[c]
            selections.append(Selection(slot.percept, slot.role, cands, best.concept_id, len(slot.values), best.extends))
        base = self.learner_.goal_
        self.goal_ = TaskGoal(base.task, tuple(criteria), tuple(expectations), n_demonstrations=base.n_demonstrations,
                              teachers=base.teachers)
        self.selections_ = selections

    def _term(self, slot: Slot, c: int) -> GoalTerm:
        """The term of candidate c: a concept refined by the values and answered examples it
        holds (a fitted candidate was fitted to hold them all: `refitted`)."""
        score, model = slot.candidates[c], slot.models[c]
        if score.kind == CONCEPT:
            examples = self._examples.get((slot.role, slot.percept))
            values = slot.values if examples is None else np.vstack([slot.values, examples])
            return GoalTerm(slot.percept, slot.role, model.refined(values), score.concept_id, score.name)
        if score.kind == GENERAL:
            return GoalTerm(slot.percept, slot.role, model, score.concept_id, score.name)
        return GoalTerm(slot.percept, slot.role, model)

    def provenance(self) -> list[dict[str, Any]]:
        """The exchanges as JSON (what the goal file records, and what a replay reads)."""
        self._check_fitted()
        return [e.to_json() for e in self.exchanges_]

    def summary(self) -> str:
        """Each question, its answer and what it changed."""
        self._check_fitted()
        if not self.exchanges_:
            return "  no questions asked"
        lines = []
        for i, e in enumerate(self.exchanges_, 1):
            q = e.question
            lines.append(f"  Q{i} ({q.describe}): {q.question.text}")
            lines.append(f"      {e.by or 'answer'}: {e.reply}")
            if e.changes:
                lines += [f"      changed {c.describe}" for c in e.changes]
            else:
                lines.append("      changed nothing")
        return "\n".join(lines)
