"""Learning a task goal from demonstrations, with or without a concept library.

Without a library, hC is the conjunction of PCA models of every percept of B_delta at tS
and hE of the percepts that changed (the paper's continuous models). With a library, each
base percept p_j of C or E is modelled by ONE choice among the grounded concepts of p_j,
the extension of one of them, the percept's general concept ("any") and a new continuous
model, scored by one criterion that weighs how well a model predicts the values against
how much it could have fitted: the size principle with an outlier share, fitted models
scored prequentially (`learning.choice`, docs/learner.md). The ranked candidates, each
with its log score and normalised posterior, are exposed per percept and role
(`selections_`). The continuous models, and the extensions, are grounded as new concepts
after the task.

`GoalLearner(paper=True)` learns exactly as the paper did (Chao, Cakmak & Thomaz 2011,
eq. 5): likelihood P(D|p') the fraction of this task's demonstrations consistent with p';
the version space V of the candidates whose likelihood reaches `consistency_tolerance`
(1.0, "maximal consistency"); prior P(p') proportional to 1 / volume(p'), the more
specific concept preferred; the top-ranked p' in V replaces p_j, and when V is empty the
continuous model of p_j is the fallback.
"""

import collections
import dataclasses
import inspect
import math
import numbers
from collections.abc import Callable, Mapping, Sequence

import numpy as np
import numpy.typing as npt

from learning.choice import (
    CONCEPT,
    CRITERIA,
    ChoiceSets,
    EXTENSION,
    GENERAL,
    KINDS,
    NEW,
    PREQUENTIAL,
    Universe,
    canonical,
    canonical_order,
    extension_score,
    fixed_score,
    log_density,
    logsumexp,
    new_model_score,
    orderings,
    softmax,
)
from learning.concepts import GENERAL_PREFIX, Concept, ConceptLibrary
from learning.demonstration import DemonstrationAnalysis, analyse_demonstration
from learning.goal import CRITERION, EXPECTATION, ROLES, GoalTerm, TaskGoal
from learning.joint import joint_marginals, percept_group
from learning.kinds import DEFAULT_KIND_GROUPS, GroupHypothesis, answers_missed, fixed, kind_group
from learning.model import AXES, DEFAULT_C, FRAME, PCA, PerceptModel

# rho: one value in a hundred may come from anywhere (a teacher's slip, a perception error);
# chosen on the generalisation suite among 0.005, 0.01, 0.02 and 0.05 (docs/learner.md).
DEFAULT_OUTLIER_SHARE = 0.01
# Where an object is, in the table's frame and in the shelf's: one place, two frames.
DEFAULT_FRAME_GROUPS = (("location", "shelf_location"),)
from perception.percepts import BASE_PERCEPTS, PerceptSet
from perception.state import Demonstration


@dataclasses.dataclass(frozen=True)
class CandidateScore:
    """One candidate model of a percept of the task, scored.

    Attributes:
        concept_id: the library concept (a grounded one, or the general concept "any:p");
            None for a new continuous model and for an extension.
        name: its label (or id); for an extension "<name>, extended", for a new model
            "new model".
        kind: "concept", "extension", "general" or "new".
        log_score: the criterion's log score (see `learning.choice`); in the paper's
            mode log P(D|p') + log P(p').
        posterior: exp(log_score) normalised over every candidate of the percept and role
            (in the paper's mode: P(p'|D) within the version space, 0 outside it).
        likelihood: the share of the values the candidate's region holds (the paper's
            P(D|p'): the fraction of demonstrations consistent with it).
        log_share: log |h|, the share of the percept's observed range the region takes
            (0: as broad as everything observed).
        extends: for an extension, the concept it grew from.
        log_prior: the paper's log P(p') (normalised over the concepts; larger = more
            specific); None outside the paper's mode.
        in_version_space: the paper's version space (likelihood reached the consistency
            tolerance); None outside the paper's mode.
        informativeness: the share of the observed values the region rejects (None when
            the library has observed nothing).
    """

    concept_id: str | None
    name: str
    kind: str
    log_score: float
    posterior: float
    likelihood: float
    log_share: float | None = None
    extends: str | None = None
    log_prior: float | None = None
    in_version_space: bool | None = None
    informativeness: float | None = None


@dataclasses.dataclass(frozen=True)
class Selection:
    """How one percept of the task was modelled: the ranked posterior over its candidates.

    Attributes:
        percept: the base percept.
        role: "criterion" or "expectation".
        candidates: every candidate, best first (the chosen one first).
        chosen: the library concept used (a grounded one or the general concept), or None
            when a new continuous model or an extension was.
        n_values: how many demonstration values the choice was made on.
        extended: when an extension was chosen, the concept it grew from.
    """

    percept: str
    role: str
    candidates: tuple[CandidateScore, ...]
    chosen: str | None
    n_values: int
    extended: str | None = None

    @property
    def fallback(self) -> bool:
        """Whether a new continuous model of the percept was used."""
        return self.chosen is None and self.extended is None

    @property
    def kind(self) -> str:
        """The chosen candidate's kind: "concept", "general", "extension" or "new"."""
        if self.extended is not None:
            return EXTENSION
        if self.chosen is None:
            return NEW
        return GENERAL if self.chosen.startswith(GENERAL_PREFIX) else CONCEPT

    def to_json(self) -> dict:
        return dataclasses.asdict(self)


@dataclasses.dataclass(frozen=True, eq=False)
class DemonstrationTable:
    """The accepted analyses stacked per percept, for fast fitting and coverage.

    Attributes:
        analyses: the accepted analyses, in order.
        start: percept -> array of shape (n, m): B_delta's values at tS.
        end: percept -> array of shape (n, m): B_delta's values at tE.
        changed: percept -> bool array of shape (n,): whether it changed.
    """

    analyses: tuple[DemonstrationAnalysis, ...]
    start: dict[str, npt.NDArray[np.float64]]
    end: dict[str, npt.NDArray[np.float64]]
    changed: dict[str, npt.NDArray[np.bool_]]

    @classmethod
    def from_analyses(cls, analyses: Sequence[DemonstrationAnalysis], percepts: PerceptSet) -> "DemonstrationTable":
        accepted = tuple(a for a in analyses if a.accepted)
        start, end, changed = {}, {}, {}
        for name in percepts:
            dim = percepts[name].dim
            start[name] = np.array([a.start_belief.values[name] for a in accepted]).reshape(-1, dim)
            end[name] = np.array([a.end_belief.values[name] for a in accepted]).reshape(-1, dim)
            changed[name] = np.array([name in a.changed for a in accepted], dtype=bool)
        return cls(accepted, start, end, changed)

    def __len__(self) -> int:
        return len(self.analyses)

    def subset(self, index: npt.ArrayLike) -> "DemonstrationTable":
        idx = np.asarray(index, dtype=int)
        return DemonstrationTable(
            tuple(self.analyses[i] for i in idx),
            {k: v[idx] for k, v in self.start.items()},
            {k: v[idx] for k, v in self.end.items()},
            {k: v[idx] for k, v in self.changed.items()},
        )


@dataclasses.dataclass(frozen=True, eq=False)
class FrameChoice:
    """A frame group chosen as one in a role (internal, for the questions): each percept's
    candidates scored on their own values, and the score of "any" in every frame."""

    role: str
    percepts: tuple[str, ...]
    own: dict[str, list[tuple[CandidateScore, "PerceptModel"]]]
    everywhere: float


def new_place_prior(frames: int) -> float:
    """The log prior of a new model of a place in one of a frame group's `frames` frames.

    A concept of the library is a place in the one frame it was grounded in, and "any" is
    one hypothesis however many frames it is "any" in; a new place is one hypothesis too,
    whose frame the values must tell. Each frame's new model is it in one frame: 1 / F of
    its prior (docs/learner.md, "One place, one frame"). Without it, a new place weighed F
    times a concept's, and two end spots that happened to lie close in the shelf's frame
    made a box of them there over the library's "right side of the table"."""
    return -math.log(frames)


def _new_places_priced(
    scored: dict[str, list[tuple[CandidateScore, "PerceptModel"]]]
) -> dict[str, list[tuple[CandidateScore, "PerceptModel"]]]:
    """A frame group's candidates with each new model's score plus `new_place_prior`."""
    prior = new_place_prior(len(scored))
    return {p: [(dataclasses.replace(s, log_score=s.log_score + prior) if s.kind == NEW else s, m) for s, m in rows]
            for p, rows in scored.items()}


def _one_frame(
    scored: dict[str, list[tuple[CandidateScore, "PerceptModel"]]]
) -> tuple[dict[str, list[tuple[CandidateScore, "PerceptModel"]]], float]:
    """The candidates of percepts that are one quantity in different frames, chosen as one.

    A hypothesis of the group models the quantity in one frame, h in frame f, and leaves
    the others "any": its score is S_f(h), what h alone says of the values (the group's
    "any" everywhere: the best of the frames' general concepts' scores). Scoring each frame
    as its own term would count each place twice, as evidence for a region in every frame,
    and the conjunction of regions fitted to the same values holds less of the place than
    any one of them. Each percept's candidates come back with their marginal posterior
    P(percept takes c) over the group's hypotheses (its general concept: every hypothesis
    that puts the quantity in another frame), log_score the log of that marginal's weight,
    the group's choice first; and the score of "any" everywhere.
    """
    frames = list(scored)
    general = {f: next(k for k, (s, _) in enumerate(scored[f]) if s.kind == GENERAL) for f in frames}
    # The group's hypotheses: (frame, index of its candidate); "any" everywhere once.
    hypotheses = [(f, k) for f in frames for k, (s, _) in enumerate(scored[f]) if s.kind != GENERAL]
    everywhere = max(frames, key=lambda f: (round(scored[f][general[f]][0].log_score, 9), -frames.index(f)))
    hypotheses.append((everywhere, general[everywhere]))
    logs = np.array([scored[f][k][0].log_score for f, k in hypotheses])
    total = logsumexp(logs)
    # The most probable hypothesis; ties as the learner breaks them within a percept (its
    # ranking), then by the group's order of frames.
    best = min(range(len(hypotheses)), key=lambda j: (-round(float(logs[j]), 9), hypotheses[j][1],
                                                      frames.index(hypotheses[j][0])))
    best_frame, best_index = hypotheses[best]
    out = {}
    for f in frames:
        own = {k: float(logs[j]) for j, (g, k) in enumerate(hypotheses) if g == f and k != general[f]}
        elsewhere = [float(logs[j]) for j, (g, k) in enumerate(hypotheses) if g != f or k == general[f]]
        weights = {**own, general[f]: logsumexp(np.array(elsewhere))}
        chosen = best_index if f == best_frame and best_index != general[f] else general[f]
        order = [chosen] + sorted((k for k in weights if k != chosen), key=lambda k: (-round(weights[k], 9), k))
        out[f] = [(dataclasses.replace(scored[f][k][0], log_score=weights[k], posterior=float(math.exp(weights[k] - total))),
                   scored[f][k][1]) for k in order]
    return out, float(logs[-1])


class NoUsableDemonstrationsError(ValueError):
    """Every demonstration was rejected (the reasons are in `rejected`), or none was there to
    learn from (`dropped`: why the recordings that were made could not be kept)."""

    def __init__(self, task: str, rejected: Sequence[DemonstrationAnalysis], dropped: Sequence[str] = ()) -> None:
        self.rejected = list(rejected)
        self.dropped = list(dropped)

        def most_often(reasons: Sequence[str]) -> str:
            return "; ".join(f"{n} x {r}" for r, n in collections.Counter(reasons).most_common(3))

        if self.dropped and not self.rejected:
            super().__init__(
                f"task {task!r}: no demonstration to learn from: all {len(self.dropped)} recordings were dropped "
                f"({most_often(self.dropped)}); change what stops them (for a layout that cannot be drawn: "
                "fewer objects in the scenario, or looser layout margins)"
            )
            return
        reasons = most_often([a.reason for a in self.rejected])
        super().__init__(
            f"task {task!r}: none of the {len(self.rejected)} demonstrations is usable"
            + (f" ({reasons})" if reasons else " (there were none)")
            + "; record demonstrations in which exactly one object visibly moves"
        )


class GoalLearner:
    """Learns hC and hE of one task from its demonstrations.

    Parameters:
        percepts: the base percept set (names, dimensions, noise thresholds).
        library: grounded concepts available for transfer, or None (continuous only).
        c: tau_i = c * sigma_i (the paper's 2.5).
        sigma_floor_scale: sigma_i >= sigma_floor_scale * eps_j / c (1.0: the tolerance
            along a degenerate direction is the noise threshold eps_j).
        expectation_support: a percept enters E when it changed in at least this share of
            the usable demonstrations.
        ambiguity_ratio: see `analyse_demonstration`.
        paper: learn exactly as the paper did (eq. 5: the version space of the concepts
            consistent with the demonstrations, the prior for the more specific, the
            continuous fallback); False makes one choice per percept and role by
            `criterion`.
        consistency_tolerance: the paper's mode only: a concept is in the version space
            when P(D|p') reaches this (1.0: consistent with every demonstration, as in the
            paper).
        criterion: how the candidates are scored: "prequential" (fitted models predict
            each value from the values before it) or "occam" (fitted models score the
            values at their fit times an Occam factor); see `learning.choice`.
        outlier_share: rho, the share of values that may come from anywhere (a teacher's
            slip, a perception error): a concept that misses one value of many is not
            thereby ruled out.
        orderings: the orderings a prequential score averages over for more than 4 values
            (all of them up to 4).
        seed: seeds those orderings.
        frame_groups: groups of percepts that describe one quantity in different frames
            (where an object is, on the table and relative to the shelf). In each role the
            quantity is modelled in one frame of its group, the others "any": the
            hypotheses of the group are each frame's candidates, scored on their own
            values, so that one place is not counted as evidence twice (docs/learner.md,
            "One place, one frame"). None: the location and the shelf location, where the
            percept set has both; () models every percept on its own.
        kind_groups: groups of percepts that one thing, the kind of object, decides
            (width, height, corners, area). hC is chosen as one hypothesis: a whole kind
            per group (a source task's concepts of the group together, their extension, a
            new kind, "any"), a place in one frame, each other percept's candidate, scored
            together on the objects as wholes; its terms are the most probable joint's
            (docs/learner.md, "One kind, one hypothesis; hC as one hypothesis"). None: that
            group, where the percept set has it; () a percept of its own each.
        choice_sets: size a place criterion (a frame group's, in hC) by the objects each
            demonstration's teacher chose among, those the goal's other criteria accept
            and its expectations do not yet hold, instead of by everything seen
            (docs/learner.md, "Sizing the start place by the teacher's choices": better
            from few demonstrations where the place does not matter, worse for asking
            where it does; not the default); prequential criterion only.
        place_axes: the axes of a place's boxes (the percepts of the frame groups): "frame",
            square with the frame the place is measured in (the table's edges, the shelf's),
            or "pca", the principal axes of the values, as the paper has every model
            (docs/learner.md, "A place's box is square with its frame"). The paper's mode
            uses "pca" whatever this says.

    Attributes (after `fit`):
        goal_: the learned TaskGoal.
        analyses_: every demonstration's analysis, in order.
        rejected_: the rejected analyses (each with its reason).
        selections_: how each percept of C and E was modelled, with ranked candidates.
        table_: the usable demonstrations stacked per percept.
        task_: the task's name.

    Attributes (after `ground`):
        held_back_: (role, percept) -> why that continuous term did not become a concept.
    """

    def __init__(
        self,
        *,
        percepts: PerceptSet = BASE_PERCEPTS,
        library: ConceptLibrary | None = None,
        c: float = DEFAULT_C,
        sigma_floor_scale: float = 1.0,
        expectation_support: float = 0.5,
        ambiguity_ratio: float = 0.8,
        paper: bool = False,
        consistency_tolerance: float = 1.0,
        criterion: str = PREQUENTIAL,
        outlier_share: float = DEFAULT_OUTLIER_SHARE,
        orderings: int = 12,
        seed: int = 0,
        frame_groups: tuple[tuple[str, ...], ...] | None = None,
        kind_groups: tuple[tuple[str, ...], ...] | None = None,
        choice_sets: bool = False,
        place_axes: str = FRAME,
    ) -> None:
        self.percepts = percepts
        self.library = library
        self.c = c
        self.sigma_floor_scale = sigma_floor_scale
        self.expectation_support = expectation_support
        self.ambiguity_ratio = ambiguity_ratio
        self.paper = paper
        self.consistency_tolerance = consistency_tolerance
        self.criterion = criterion
        self.outlier_share = outlier_share
        self.orderings = orderings
        self.seed = seed
        self.frame_groups = frame_groups
        self.kind_groups = kind_groups
        self.choice_sets = choice_sets
        self.place_axes = place_axes

    def clone(self, **changes: object) -> "GoalLearner":
        """An unfitted learner with this one's parameters, `changes` applied."""
        names = [n for n in inspect.signature(GoalLearner.__init__).parameters if n != "self"]
        unknown = set(changes) - set(names)
        if unknown:
            raise TypeError(f"GoalLearner has no parameters {sorted(unknown)}")
        return GoalLearner(**{**{n: getattr(self, n) for n in names}, **changes})

    def _validate_params(self) -> None:
        def positive(name: str, value: object, *, upper: float | None = None, open_upper: bool = False) -> None:
            ok = isinstance(value, numbers.Real) and not isinstance(value, bool) and math.isfinite(value)
            ok = ok and value > 0 and (upper is None or (value < upper if open_upper else value <= upper))
            if not ok:
                bound = f"in (0, {upper}{')' if open_upper else ']'}" if upper is not None else "> 0"
                raise ValueError(f"{name}={value!r} must be a finite number {bound}")

        positive("c", self.c)
        positive("sigma_floor_scale", self.sigma_floor_scale)
        positive("consistency_tolerance", self.consistency_tolerance, upper=1.0)
        positive("expectation_support", self.expectation_support, upper=1.0)
        positive("ambiguity_ratio", self.ambiguity_ratio, upper=1.0)
        positive("outlier_share", self.outlier_share, upper=1.0, open_upper=True)
        for name in ("paper", "choice_sets"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name}={getattr(self, name)!r} must be True or False")
        if self.criterion not in CRITERIA:
            raise ValueError(f"criterion={self.criterion!r} must be one of {CRITERIA}")
        if self.place_axes not in AXES:
            raise ValueError(f"place_axes={self.place_axes!r} must be one of {AXES}")
        if self.choice_sets and self.criterion != PREQUENTIAL:
            raise ValueError(f"choice_sets=True sizes each value by its own demonstration's choices, which only the "
                             f"{PREQUENTIAL!r} criterion predicts value by value; criterion={self.criterion!r} "
                             f"cannot use them: pass criterion={PREQUENTIAL!r} or choice_sets=False")
        for name in ("orderings", "seed"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < (1 if name == "orderings" else 0):
                raise ValueError(f"{name}={value!r} must be an integer >= {1 if name == 'orderings' else 0}")
        if not isinstance(self.percepts, PerceptSet):
            raise ValueError(f"percepts={self.percepts!r} must be a PerceptSet")
        for name, example in (("frame_groups", "(('location', 'shelf_location'),)"),
                              ("kind_groups", "(('width', 'height', 'corners', 'area'),)")):
            groups = getattr(self, name)
            groups = () if groups is None else groups
            if isinstance(groups, str) or not isinstance(groups, (tuple, list)) or any(
                isinstance(g, str) or not isinstance(g, (tuple, list)) or len(g) < 2 or len(set(g)) != len(g)
                or any(p not in self.percepts for p in g) for g in groups
            ):
                raise ValueError(f"{name}={groups!r} must be groups of two or more distinct percepts of "
                                 f"{tuple(self.percepts)}, e.g. {example}")
            grouped = [p for g in groups for p in g]
            if len(grouped) != len(set(grouped)):
                raise ValueError(f"{name}={groups!r}: a percept may be in one group only")
        framed = {p for g in self._frame_groups() for p in g}
        both = sorted(framed & {p for g in self._kind_groups() for p in g})
        if both:
            raise ValueError(f"percepts {both} are in a frame group and a kind group; a percept may be in one")
        if self.library is not None:
            if not isinstance(self.library, ConceptLibrary):
                raise ValueError(f"library={self.library!r} must be a ConceptLibrary or None")
            if self.library.percepts != self.percepts:
                raise ValueError(
                    f"the library's percept set ({self.library.percepts!r}) differs from the learner's "
                    f"({self.percepts!r}); a library only transfers between tasks over the same percepts"
                )

    def fit(
        self, demonstrations: Sequence[Demonstration | DemonstrationAnalysis], *, task: str | None = None
    ) -> "GoalLearner":
        """Learn the goal.

        Args:
            demonstrations: the task's demonstrations, or their analyses (from
                `analyse_demonstration`, to skip re-analysing).
            task: the task's name (default: the demonstrations' task field).

        Returns:
            self.

        Raises:
            NoUsableDemonstrationsError: every demonstration was rejected.
        """
        self._validate_params()
        analyses = [
            d if isinstance(d, DemonstrationAnalysis)
            else analyse_demonstration(d, self.percepts, ambiguity_ratio=self.ambiguity_ratio)
            for d in demonstrations
        ]
        self.task_ = task if task is not None else next((a.task for a in analyses if a.task), "task")
        self.analyses_ = analyses
        self.rejected_ = [a for a in analyses if not a.accepted]
        table = DemonstrationTable.from_analyses(analyses, self.percepts)
        if len(table) == 0:
            raise NoUsableDemonstrationsError(self.task_, self.rejected_)
        self.table_ = table
        self._prepare()
        self.goal_, self.selections_ = self._fit_table(table)
        return self

    def _prepare(self) -> None:
        """Per-fit state that does not depend on the task's demonstrations: each percept's
        grounded concepts, their informativeness, the general concept and the observed
        values."""
        library = self.library
        self._candidates: dict[str, list[Concept]] = {}
        self._general: dict[str, Concept | None] = {}
        self._informativeness: dict[str, float | None] = {}
        self._reference: dict[tuple[str, str], npt.NDArray[np.float64] | None] = {}
        if library is None:
            return
        for name in self.percepts:
            self._candidates[name] = library.candidates(name)
            self._general[name] = None if self.paper else library.general(name)
            self._reference.update({(role, name): library.reference_for(role, name) for role in ROLES})
            self._informativeness.update({c.id: library.informativeness(c) for c in self._candidates[name]})

    def _fit_table(
        self, table: DemonstrationTable, *, given: Mapping[tuple[str, str], npt.NDArray[np.float64]] | None = None,
        answer_noise: float | None = None,
    ) -> tuple[TaskGoal, list[Selection]]:
        """The goal and selections for the usable demonstrations in `table`; `given`: per
        (role, percept), values known to be examples besides the demonstrations' (a
        person's answers, `AskingLearner`, in the order they came, each wrong with the
        chance `answer_noise`), which the fitted candidates (extensions, the new model) and
        the general concept are grown to hold (`_choose`)."""
        n = len(table)
        values = self._role_values(table)
        examples = {role: {p: v for (r, p), v in (given or {}).items() if r == role} for role in ROLES}
        self._scored: dict[tuple[str, str], list[tuple[CandidateScore, PerceptModel]]] = {}
        self._frame_choices: list[FrameChoice] = []
        self._criteria_joint: list = []
        terms: dict[str, list[GoalTerm]] = {CRITERION: [], EXPECTATION: []}
        selections = []
        for role in ROLES:
            if self.paper or self.library is None:
                chosen = {name: self._paper_term(name, role, self._canonical(X, None)[0], self._candidates.get(name, []))
                          for name, (X, _) in values[role].items()}
            else:
                chosen = self._choose_role(role, values[role], given=examples[role], answer_noise=answer_noise)
            for name in values[role]:
                term, sel = chosen[name]
                terms[role].append(term)
                selections.append(sel)
        if not (self.paper or self.library is None) and self.choice_sets:
            terms[CRITERION], selections = self._choose_places(table, values[CRITERION], terms, selections,
                                                               given=examples[CRITERION], answer_noise=answer_noise)
        teachers = tuple(sorted({a.teacher for a in table.analyses if a.teacher}))
        goal = TaskGoal(self.task_, tuple(terms[CRITERION]), tuple(terms[EXPECTATION]), n_demonstrations=n,
                        teachers=teachers)
        return goal, selections

    def _role_values(
        self, table: DemonstrationTable
    ) -> dict[str, dict[str, tuple[npt.NDArray[np.float64], npt.NDArray[np.float64] | None]]]:
        """Per role: percept -> the values its term is chosen on (and, for an expectation,
        their start values). An expectation is modelled where enough demonstrations changed
        the percept."""
        values: dict[str, dict[str, tuple[npt.NDArray[np.float64], npt.NDArray[np.float64] | None]]] = {
            CRITERION: {name: (table.start[name], None) for name in self.percepts},
            EXPECTATION: {},
        }
        for name in self.percepts:
            mask = table.changed[name]
            if mask.sum() == 0 or mask.sum() < self.expectation_support * len(table):
                continue
            values[EXPECTATION][name] = (table.end[name][mask], table.start[name][mask])
        return values

    def _choose_places(
        self,
        table: DemonstrationTable,
        values: dict[str, tuple[npt.NDArray[np.float64], npt.NDArray[np.float64] | None]],
        terms: dict[str, list[GoalTerm]],
        selections: list[Selection],
        *,
        given: Mapping[str, npt.NDArray[np.float64]] | None = None,
        answer_noise: float | None = None,
    ) -> tuple[list[GoalTerm], list[Selection]]:
        """hC's place chosen again, each candidate sized by the objects the teachers chose
        among (`ChoiceSets`): in each demonstration, the objects of its start scene that
        the goal's other criteria accept and its expectations do not hold yet, the object
        moved among them.

        Sized by everything seen, a place that holds half the table holds half of what
        was seen, and every demonstration inside it is evidence for it, by a factor of
        two. But a teacher of T3 chooses among the green tea bags of the scene, often
        one: whichever half of the table it lay in, nothing else was there to be chosen,
        and the place set it apart from nothing. So a place explains a demonstration by
        the share of those choices it holds, and a place that held every choice in every
        demonstration ties with "anywhere" and is not learned (docs/learner.md, "Sizing the
        start place by the teacher's choices")."""
        groups = [tuple(p for p in g if p in values) for g in self._frame_groups()]
        places = {p for g in groups if len(g) > 1 for p in g}
        if not places or any(a.demonstration is None for a in table.analyses):
            return terms[CRITERION], selections
        others = [t for t in terms[CRITERION] if t.percept not in places]
        goal = TaskGoal(self.task_, tuple(others), tuple(terms[EXPECTATION]))
        choices: dict[str, list[npt.NDArray[np.float64]]] = {p: [] for p in places}
        for a in table.analyses:
            beliefs = [b for b in a.demonstration.start.beliefs
                       if not b.merged and all(p in b.values for p in self.percepts)]
            scene = {p: np.array([b.values[p] for b in beliefs]).reshape(len(beliefs), -1) for p in self.percepts}
            done = goal.expectation_members(scene) if goal.expectations else np.zeros(len(beliefs), dtype=bool)
            chosen = goal.criteria_members(scene) & ~done
            chosen |= np.array([b.id == a.start_belief.id for b in beliefs], dtype=bool)
            if not chosen.any():
                return terms[CRITERION], selections
            for p in places:
                choices[p].append(scene[p][chosen])
        place_values = {p: values[p] for p in sorted(places, key=list(values).index)}
        sets = {p: ChoiceSets.of(choices[p]) for p in place_values}
        self._frame_choices = [g for g in self._frame_choices
                               if not (g.role == CRITERION and set(g.percepts) <= places)]
        again = self._choose_role(CRITERION, place_values, choice_sets=sets, given=given, answer_noise=answer_noise)
        criteria = [again[t.percept][0] if t.percept in again else t for t in terms[CRITERION]]
        selections = [again[s.percept][1] if s.role == CRITERION and s.percept in again else s for s in selections]
        return criteria, selections

    def _choose_role(
        self,
        role: str,
        values: dict[str, tuple[npt.NDArray[np.float64], npt.NDArray[np.float64] | None]],
        *,
        choice_sets: dict[str, ChoiceSets] | None = None,
        given: Mapping[str, npt.NDArray[np.float64]] | None = None,
        answer_noise: float | None = None,
    ) -> dict[str, tuple[GoalTerm, Selection]]:
        """Every percept's term and selection in one role, the percepts of a frame group
        chosen together (see `_one_frame`); a percept in `choice_sets` sized by them (in
        the demonstrations' order); `given`: per percept, examples besides X (`_choose`)."""
        out: dict[str, tuple[GoalTerm, Selection]] = {}
        scored: dict[str, list[tuple[CandidateScore, PerceptModel]]] = {}
        fitted_on: dict[str, npt.NDArray[np.float64]] = {}
        for name, (X, before) in values.items():
            sets = None if choice_sets is None else choice_sets.get(name)
            if sets is not None:
                sets = sets.take(canonical_order(np.asarray(X, dtype=np.float64)))
            fitted_on[name], before = self._canonical(X, before)
            scored[name] = self._choose(name, fitted_on[name], self._candidates.get(name, []), before=before,
                                        reference=self._reference.get((role, name)), choice_sets=sets,
                                        given=(given or {}).get(name), answer_noise=answer_noise)
        joint = self._joint_criteria(scored, values, given=given, answer_noise=answer_noise) \
            if role == CRITERION else None
        if joint is not None:
            scored.update(joint)
        for group in self._frame_groups() if joint is None else ():
            members = tuple(p for p in group if p in scored)
            if len(members) > 1 and all(any(s.kind == GENERAL for s, _ in scored[p]) for p in members):
                own = _new_places_priced({p: scored[p] for p in members})
                marginal, everywhere = _one_frame(own)
                scored.update(marginal)
                self._frame_choices.append(FrameChoice(role, members, own, everywhere))
        for name, rows in scored.items():
            X = fitted_on[name]
            self._scored[(role, name)] = rows
            best, model = rows[0]
            selection = Selection(name, role, tuple(s for s, _ in rows), best.concept_id, len(X), best.extends)
            out[name] = (self._term_of(name, role, best, model, X), selection)
        return out

    def _frame_groups(self) -> tuple[tuple[str, ...], ...]:
        if self.frame_groups is not None:
            return tuple(tuple(g) for g in self.frame_groups)
        return tuple(g for g in DEFAULT_FRAME_GROUPS if all(p in self.percepts for p in g))

    def _kind_groups(self) -> tuple[tuple[str, ...], ...]:
        if self.kind_groups is not None:
            return tuple(tuple(g) for g in self.kind_groups)
        return tuple(g for g in DEFAULT_KIND_GROUPS if all(p in self.percepts for p in g))

    def _joint_criteria(
        self,
        scored: dict[str, list[tuple[CandidateScore, PerceptModel]]],
        values: dict[str, tuple[npt.NDArray[np.float64], npt.NDArray[np.float64] | None]],
        *,
        given: Mapping[str, npt.NDArray[np.float64]] | None = None,
        answer_noise: float | None = None,
    ) -> dict[str, list[tuple[CandidateScore, PerceptModel]]] | None:
        """hC chosen as one hypothesis (`learning.joint`): each percept's candidates ranked
        by the best joint that takes them (log_score its score; posterior the marginal), a
        kind group's and a frame group's percepts chosen as one; None where hC cannot be scored on whole
        objects (what was seen not one row per object, a percept without a general concept,
        a kind's percepts given different answers, places sized by choice sets)."""
        members = list(scored)
        refs = {p: self._reference.get((CRITERION, p)) for p in members}
        Y = {p: np.asarray(given[p], dtype=np.float64).reshape(len(given[p]), -1)
             for p in members if given and len(given.get(p, ()))}
        kinds_answered = [{len(Y.get(p, ())) for p in g if p in scored} for g in self._kind_groups()]
        if (self.choice_sets or any(r is None for r in refs.values()) or len({len(r) for r in refs.values()}) != 1
                or any(len(k) > 1 for k in kinds_answered)
                or not all(any(s.kind == GENERAL for s, _ in scored[p]) for p in members)):
            return None
        raw = {p: np.asarray(values[p][0], dtype=np.float64) for p in members}
        order = canonical_order(np.hstack([raw[p] for p in members]))
        X = {p: raw[p][order] for p in members}
        U = {p: Universe.of(refs[p], X[p]).points for p in members}
        perms = orderings(len(order), count=self.orderings, seed=self.seed)
        eps_a = self.outlier_share if answer_noise is None else answer_noise
        surprise = math.log(eps_a) - math.log1p(-eps_a)
        general = {p: next(k for k, (s, _) in enumerate(scored[p]) if s.kind == GENERAL) for p in members}
        concepts = {s.concept_id: m for p in members for s, m in scored[p] if s.kind == CONCEPT}

        def grows(p: str, s: CandidateScore) -> float:
            # What the answers cost a fitted candidate: each one its region, grown to the
            # objects and the answers before it, did not hold.
            if p not in Y or s.kind not in (EXTENSION, NEW):
                return 0.0
            region = (lambda V: self._new_model(p, V)) if s.kind == NEW else \
                (lambda V: concepts[s.extends].extended(V, pad=self.percepts[p].eps))
            return surprise * answers_missed({p: region}, X, Y)

        def alone(p: str, others: Mapping[str, int] | None = None) -> list[GroupHypothesis]:
            hyps = percept_group(p, scored[p], X[p], U[p], perms, pad=self.percepts[p].eps, c=self.c,
                                 axes=self._axes_of(p),
                                 sigma_floor=self.sigma_floor_scale * self.percepts[p].eps / self.c, others=others)
            return [dataclasses.replace(h, answers=grows(p, scored[p][h.parts[p]][0])) for h in hyps]

        groups: list[list[GroupHypothesis]] = []
        covered: set[str] = set()
        for group in self._kind_groups():
            kinds = [p for p in group if p in scored]
            if len(kinds) < 2:
                continue
            sources: dict[str, dict[str, int]] = {}
            for p in kinds:
                for k, (s, _) in enumerate(scored[p]):
                    if s.kind == CONCEPT:
                        sources.setdefault(self.library[s.concept_id].task, {}).setdefault(p, k)
            groups.append(kind_group(
                {p: scored[p] for p in kinds}, {p: X[p] for p in kinds}, {p: U[p] for p in kinds}, perms, sources,
                pads={p: self.percepts[p].eps for p in kinds}, new_model=self._new_model, c=self.c,
                sigma_floors={p: self.sigma_floor_scale * self.percepts[p].eps / self.c for p in kinds},
                given={p: Y[p] for p in kinds} if all(p in Y for p in kinds) else None, surprise=surprise))
            covered.update(kinds)
        frames = []
        for group in self._frame_groups():
            places = [p for p in group if p in scored and p not in covered]
            if len(places) < 2:
                continue
            anywhere = {f: general[f] for f in places}
            hyps = [GroupHypothesis("anywhere", GENERAL, anywhere,
                                    tuple(fixed(scored[f][general[f]][1], X[f], U[f], perms) for f in places))]
            for f in places:
                hyps += [dataclasses.replace(h, log_prior=new_place_prior(len(places))) if h.kind == NEW else h
                         for h in alone(f, {o: general[o] for o in places if o != f}) if h.kind != GENERAL]
            groups.append(hyps)
            frames.append(tuple(places))
            covered.update(places)
        groups += [alone(p) for p in members if p not in covered]
        summed, best, joints = joint_marginals(groups, {p: len(scored[p]) for p in members}, self.outlier_share)
        logs = np.array([score for _, score in joints])
        total = logsumexp(logs)
        out = {}
        for p in members:
            # Ranked, and weighed for the questions, by the best joint that takes each
            # candidate, so that the choice is the most probable joint's; the posterior is
            # the marginal.
            w = best[p]
            order_p = sorted(w, key=lambda k: (-round(w[k], 9), k))
            out[p] = [(dataclasses.replace(scored[p][k][0], log_score=w[k],
                                           posterior=float(math.exp(summed[p][k] - total))), scored[p][k][1])
                      for k in order_p]
        for places in frames:
            # For the questions, as `_one_frame` leaves it: each frame's candidates weighed by
            # the best joint that takes them, "any" in every frame by the best that leaves it so.
            every = logs[[all(any(h.parts.get(f) == general[f] for h in combo) for f in places)
                          for combo, _ in joints]]
            own = {f: [(dataclasses.replace(scored[f][k][0], log_score=best[f][k]), scored[f][k][1])
                       for k in range(len(scored[f])) if k != general[f]] for f in places}
            self._frame_choices.append(FrameChoice(CRITERION, places, own, float(np.max(every))))
        self._criteria_joint = joints
        return out

    @staticmethod
    def _canonical(
        X: npt.NDArray[np.float64], before: npt.NDArray[np.float64] | None
    ) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64] | None]:
        # Fitted in a canonical order, the term is a function of the set of demonstrations,
        # to the last bit: any ordering of the same demonstrations learns the same goal.
        X = canonical(np.asarray(X, dtype=np.float64))
        if before is not None and len(before) > 0:
            before = canonical(np.asarray(before, dtype=np.float64))
        return X, before

    @staticmethod
    def _term_of(percept: str, role: str, best: CandidateScore, model: PerceptModel,
                 X: npt.NDArray[np.float64]) -> GoalTerm:
        """The term of a chosen candidate."""
        if best.kind == CONCEPT:
            # The values it holds refine the concept's estimate (`PerceptModel.refined`):
            # the term still names the concept.
            return GoalTerm(percept, role, model.refined(X), best.concept_id, best.name)
        if best.kind == GENERAL:
            return GoalTerm(percept, role, model, best.concept_id, best.name)
        return GoalTerm(percept, role, model)

    def _new_model(self, percept: str, X: npt.NDArray[np.float64]) -> PerceptModel:
        eps = self.percepts[percept].eps
        return PerceptModel(c=self.c, sigma_floor=self.sigma_floor_scale * eps / self.c,
                            axes=self._axes_of(percept)).fit(X)

    def _axes_of(self, percept: str) -> str:
        """The axes of the percept's new models: a place's frame (`place_axes`), else, and
        in the paper's mode, the principal axes."""
        if self.paper or self.place_axes == PCA:
            return PCA
        return FRAME if any(percept in g for g in self._frame_groups()) else PCA

    def _choose(
        self,
        percept: str,
        X: npt.NDArray[np.float64],
        candidates: Sequence[Concept],
        *,
        before: npt.NDArray[np.float64] | None = None,
        reference: npt.NDArray[np.float64] | None = None,
        choice_sets: ChoiceSets | None = None,
        given: npt.NDArray[np.float64] | None = None,
        answer_noise: float | None = None,
        general: Concept | None = None,
    ) -> list[tuple[CandidateScore, PerceptModel]]:
        """Every candidate for the values X, scored and ranked (best first), each with the
        model it would use; the sizes are shares of `reference` (the library's observed
        values for the role, an expectation's of the start states alone; default: all of them)
        and X, or, given `choice_sets` (one per value of X, in its order), each value's
        share of its demonstration's choices. `general` is the percept's general concept
        (default: the learner's library's).

        For an expectation, `before` holds the changed objects' start values: a teacher
        moves an object that does not satisfy the task yet, so a region that held an
        object before it was moved is charged log(rho) for it, as an outlier, and
        log(1 - rho) for each that it did not hold (a region that holds everything, "any"
        or "on the table", cannot be what the demonstrations changed).

        `given` holds values known to be examples besides X (a person's answers to the
        robot's questions, in the order they came): a fitted candidate (an extension, the
        new model) and the general concept are grown to hold them too. A fitted candidate
        stands for a region that grows with its examples, and one that had to grow for an
        answer had predicted the answer wrong, as a fixed region that does not hold it
        has: each such answer costs it log(epsilon) - log(1 - epsilon) here (epsilon =
        `answer_noise`, default rho). What the answers say of every candidate otherwise
        (log(1 - epsilon) held, log(epsilon) not) is for the questions to weigh
        (`HypothesisSpace.answered`), on the regions as grown."""
        eps = self.percepts[percept].eps
        rho = self.outlier_share
        Xs = canonical(np.asarray(X, dtype=np.float64))
        if choice_sets is not None and not np.array_equal(Xs, np.asarray(X, dtype=np.float64)):
            raise ValueError("choice sets are per value: X must come in canonical order")
        # A region's size, as reported and as ties are broken, is its share of what was seen;
        # given choice sets, the score is measured by them instead.
        seen = Universe.of(self._reference.get((CRITERION, percept)) if reference is None else reference, Xs)
        universe = seen if choice_sets is None else choice_sets
        before = None if before is None or len(before) == 0 else np.asarray(before, dtype=np.float64)
        Y = None if given is None or len(given) == 0 else np.asarray(given, dtype=np.float64).reshape(len(given), -1)
        examples = Xs if Y is None else np.vstack([Xs, Y])
        eps_a = rho if answer_noise is None else answer_noise
        surprise = math.log(eps_a) - math.log1p(-eps_a)

        def grown_by(region: Callable[[npt.NDArray[np.float64]], PerceptModel]) -> float:
            # Each answer predicted by the region grown to the demonstrations and the answers before it.
            if Y is None:
                return 0.0
            return surprise * answers_missed({percept: region}, {percept: Xs}, {percept: Y})

        def unmoved(model: PerceptModel) -> float:
            if before is None:
                return 0.0
            held = int(np.sum(model.membership(before)))
            return held * math.log(rho) + (len(before) - held) * math.log1p(-rho)

        opts = {"outlier_share": rho, "criterion": self.criterion, "count": self.orderings, "seed": self.seed}
        rows: list[tuple[CandidateScore, PerceptModel]] = []
        shares = []
        for concept in candidates:
            inside = concept.model.membership(Xs).astype(bool)
            size = seen.model_log_share(concept.model)
            share = size if choice_sets is None else universe.model_log_share(concept.model)
            shares.append(share)
            score = float(np.sum(log_density(inside, share, rho))) + unmoved(concept.model)
            info = self._informativeness.get(concept.id)
            rows.append((CandidateScore(concept.id, concept.name, CONCEPT, score, 0.0, float(np.mean(inside)), size,
                                        informativeness=info), concept.model))
            if not concept.model.membership(examples).all():
                grown = concept.model.extended(examples, pad=eps)
                rows.append((CandidateScore(
                    None, f"{concept.name}, extended", EXTENSION,
                    extension_score(concept.model, Xs, universe, pad=eps, **opts) + unmoved(grown)
                    + grown_by(lambda V, m=concept.model: m.extended(V, pad=eps)), 0.0, 1.0,
                    seen.model_log_share(grown), extends=concept.id,
                ), grown))
        general = general if general is not None else self._general.get(percept)
        if general is not None:
            outside = ~general.model.membership(examples).astype(bool)
            model = general.model.extended(examples[outside], pad=eps) if outside.any() else general.model
            rows.append((CandidateScore(general.id, general.name, GENERAL, fixed_score(model, Xs, universe, rho) + unmoved(model), 0.0,
                                        1.0, seen.model_log_share(model)), model))
        # A new concept is taken to be no more specific than the most specific concept of the
        # percept the library holds (docs/learner.md, "How specific a new concept can be").
        floor = np.min(shares, axis=0) if shares else -math.inf
        new = self._new_model(percept, examples)
        rows.append((CandidateScore(
            None, "new model", NEW,
            new_model_score(Xs, universe, c=self.c, sigma_floor=new.sigma_floor, share_floor=floor, axes=new.axes,
                            **opts)
            + unmoved(new) + grown_by(lambda V: self._new_model(percept, V)), 0.0,
            float(np.mean(new.membership(Xs))), seen.model_log_share(new),
        ), new))
        # Best score first. A tie (no evidence either way, as with one value, which every
        # fitted model predicts from the universe) goes to what the library holds over a
        # model made for these values, then, sized by what was seen, to the smaller region
        # (the more specific, as the paper's prior would have it). Scores are compared to
        # 1e-9 nats: "any" scores log((1 - rho) + rho) = 0 up to rounding, and must tie
        # exactly with a score of 0.
        # Sized by the choices, a tie means that the regions set the objects moved apart from
        # the others alike, and the larger, which rules out less that no demonstration
        # ruled out, comes first: "anywhere" (or a concept that holds everything seen)
        # before any place, "on the table" before "left side of the table".
        larger = -1.0 if choice_sets is not None else 1.0
        rows.sort(key=lambda r: (-round(r[0].log_score, 9), r[0].kind in (EXTENSION, NEW),
                                 larger * round(r[0].log_share, 9), KINDS.index(r[0].kind),
                                 r[0].concept_id or r[0].extends or ""))
        posterior = softmax([r[0].log_score for r in rows])
        return [(dataclasses.replace(r[0], posterior=float(p)), r[1]) for r, p in zip(rows, posterior)]

    def _paper_term(
        self, percept: str, role: str, X: npt.NDArray[np.float64], candidates: Sequence[Concept]
    ) -> tuple[GoalTerm, Selection]:
        """The paper's eq. 5: the top of the version space, else the continuous model."""
        scores = self._score_candidates(candidates, X) if candidates else []
        chosen = next((s for s in scores if s.in_version_space), None)
        selection = Selection(percept, role, tuple(scores), None if chosen is None else chosen.concept_id, len(X))
        if chosen is not None:
            concept = next(c for c in candidates if c.id == chosen.concept_id)
            return GoalTerm(percept, role, concept.model, concept.id, concept.name), selection
        return GoalTerm(percept, role, self._new_model(percept, X)), selection

    def _score_candidates(self, candidates: Sequence[Concept], X: npt.NDArray[np.float64]) -> list[CandidateScore]:
        """The paper's scores: likelihood the fraction of consistent values, prior
        1 / volume normalised over the candidates, posterior over the version space."""
        likelihood = np.array([np.mean(c.model.membership(X)) for c in candidates])
        log_volume = np.array([c.model.log_volume() for c in candidates])
        log_prior = -log_volume - logsumexp(-log_volume)
        known = getattr(self, "_informativeness", {})
        in_v = likelihood >= self.consistency_tolerance - 1e-12
        posterior = np.zeros(len(candidates))
        log_post = np.where(likelihood > 0, np.log(np.maximum(likelihood, 1e-300)), -np.inf) + log_prior
        if in_v.any():
            inside = np.where(in_v, log_post, -np.inf)
            posterior = np.exp(inside - logsumexp(inside[in_v]))
        # Rank: the version space by posterior (ties: the smaller region), then the rest by
        # likelihood and specificity.
        order = sorted(
            range(len(candidates)),
            key=lambda k: (not in_v[k], -posterior[k], -likelihood[k], log_volume[k], candidates[k].id),
        )
        return [
            CandidateScore(
                candidates[k].id,
                candidates[k].name,
                CONCEPT,
                float(log_post[k]),
                float(posterior[k]),
                float(likelihood[k]),
                log_prior=float(log_prior[k]),
                in_version_space=bool(in_v[k]),
                informativeness=known.get(candidates[k].id),
            )
            for k in order
        ]

    def _check_fitted(self) -> None:
        if not hasattr(self, "goal_"):
            raise RuntimeError("this GoalLearner is not fitted yet; call fit(demonstrations) first")

    def ground(self, library: ConceptLibrary | None = None) -> list[Concept]:
        """Ground the goal's continuous models into `library` (default: the learner's).

        Every term that fell back to a continuous model becomes a new concept (of a task
        learned without a library, but for each role's place in the frames it is not grounded
        in and the terms the general concept explains as well: `_other_frames`,
        `_explained_by_any`); concepts the goal used record this task in `used_by`; the
        beliefs of every demonstration join the library's observed values. `goal_` is
        updated to refer to the new concepts; `held_back_` says, per (role, percept) of a
        continuous term that did not become a concept, why.

        Returns:
            The new concepts.
        """
        self._check_fitted()
        library = library if library is not None else self.library
        if library is None:
            raise ValueError("no library to ground into: pass one, or construct the learner with library=")
        if library.percepts != self.percepts:
            raise ValueError("the library's percept set differs from the learner's")
        teachers = self.goal_.teachers
        new: list[Concept] = []
        # Observed first: the frame a place is grounded in is chosen on shares of what was
        # seen, this task's scenes included.
        shown = [a.demonstration for a in self.analyses_ if a.demonstration is not None]
        library.observe([d.start for d in shown], [d.end for d in shown])
        self.held_back_: dict[tuple[str, str], str] = {}
        if not self.paper and self.library is None:
            # A task learned with a library models a place in one frame, and weighed the
            # general concept in its choice already.
            scores = self._first_task_scores(library)
            self.held_back_ = {key: "its place is grounded in another frame" for key in self._other_frames(scores)}
            self.held_back_.update({key: f"{scores[key][0].name!r} explains its values as well"
                                    for key in self._explained_by_any(scores)})
        elsewhere = set(self.held_back_)

        def grounded(term: GoalTerm) -> GoalTerm:
            if (term.role, term.percept) in elsewhere:
                return term
            if term.concept_id is not None:
                # A general concept is rebuilt from the observed values: nothing to record.
                if term.concept_id in library and not term.concept_id.startswith(GENERAL_PREFIX):
                    used = library[term.concept_id].used_by
                    if self.task_ not in used:
                        used.append(self.task_)
                return term
            concept = library.add(
                term.percept,
                term.model,
                task=self.task_,
                role=term.role,
                n_demonstrations=term.model.n_samples_,
                teachers=teachers,
            )
            new.append(concept)
            return dataclasses.replace(term, concept_id=concept.id, label=concept.name)

        criteria = tuple(grounded(t) for t in self.goal_.criteria)
        expectations = tuple(grounded(t) for t in self.goal_.expectations)
        self.goal_ = dataclasses.replace(self.goal_, criteria=criteria, expectations=expectations)
        return new

    def _first_task_scores(self, library: ConceptLibrary) -> dict[tuple[str, str], list[CandidateScore]]:
        """Per (role, percept) of a continuous term, its new model and the percept's general
        concept scored on the term's values, best first (the learner's score, sizes measured
        on what the library has seen, this task's scenes included): what decides which of a
        task's terms become concepts when it was learned without a library."""
        values = self._role_values(self.table_)
        out: dict[tuple[str, str], list[CandidateScore]] = {}
        for t in (*self.goal_.criteria, *self.goal_.expectations):
            if t.concept_id is None and t.percept in values[t.role]:
                X, before = self._canonical(*values[t.role][t.percept])
                rows = self._choose(t.percept, X, [], before=before, reference=library.reference_for(t.role, t.percept),
                                    general=library.general(t.percept))
                out[t.role, t.percept] = [score for score, _ in rows]
        return out

    def _other_frames(self, scores: Mapping[tuple[str, str], list[CandidateScore]]) -> set[tuple[str, str]]:
        """(role, percept) of the continuous terms that are not grounded because their place
        is grounded in another frame (`scores`: `_first_task_scores`).

        A task learned without a library (the first tasks) models where an object is in
        every frame, each a continuous model of the same places. Grounded in every frame,
        one region would become a concept in each, and a later task would find two
        versions of "right side of the table", the one in the shelf's frame made of the
        source task's spots as the shelf happened to stand, and take the smaller
        (docs/learner.md, "One place, one frame"). So the place is grounded in one frame per
        role: the one its values are tightest in, by the volume of its new model (the
        frames of a group measure one quantity in the same units). A place is where it is
        in the frame it is defined in; in another, the values also move as that frame moves
        from scene to scene (the shelf, by a few centimetres and up to 20 degrees), and
        spread wider. Sized by the share of what was seen, both regions hold the same
        objects and the scores tie to within what one value decides. The goal keeps its
        other terms as they were learned."""
        out: set[tuple[str, str]] = set()
        terms = {(t.role, t.percept): t for t in (*self.goal_.criteria, *self.goal_.expectations)}
        for role in ROLES:
            for group in self._frame_groups():
                members = [p for p in group if (role, p) in scores]
                if len(members) < 2:
                    continue
                volume = {p: terms[role, p].model.log_volume() for p in members}
                best = min(members, key=lambda p: (round(volume[p], 9), members.index(p)))
                out |= {(role, p) for p in members if p != best}
        return out

    @staticmethod
    def _explained_by_any(scores: Mapping[tuple[str, str], list[CandidateScore]]) -> set[tuple[str, str]]:
        """(role, percept) of the continuous terms that are not grounded because the
        percept's general concept explains their values at least as well as their new model
        does (`scores`: `_first_task_scores`).

        A task learned without a library models every percept, those that did not matter to
        it too: T1's markers come in three colours, and a region of their hues, grounded,
        is a concept that holds nine in ten of the objects seen, which a later task's values
        fall inside by chance and which rejects only the colours T1 did not show
        (docs/learner.md, "What a first task grounds"). The goal keeps the term as learned;
        it only does not become a concept."""
        return {key for key, ranked in scores.items() if ranked[0].kind == GENERAL}

    def summary(self) -> str:
        """The learned goal, each term with the concept chosen, its posterior and the
        candidates it beat."""
        self._check_fitted()
        lines = [
            f"Task {self.task_}: learned from {len(self.table_)} of {len(self.analyses_)} demonstrations"
            + (f" ({len(self.rejected_)} rejected)" if self.rejected_ else "")
        ]
        for role, title in ((CRITERION, "criteria hC (which objects)"), (EXPECTATION, "expectations hE (what must hold at the end)")):
            lines.append(f"  {title}:")
            for sel in (s for s in self.selections_ if s.role == role):
                best = sel.candidates[0] if sel.candidates else None
                others = ", ".join(f"{c.name} ({c.posterior:.2f})" for c in sel.candidates[1:4])
                beat = f"; beat {others}" if others else ""
                if sel.extended is not None:
                    grown = next(c for c in sel.candidates if c.concept_id == sel.extended)
                    lines.append(
                        f"    - {sel.percept:15s} concept {grown.concept_id} {grown.name!r} extended to hold all "
                        f"{sel.n_values} values (it held {grown.likelihood:.0%}), posterior {best.posterior:.2f}{beat}"
                    )
                elif sel.chosen is None:
                    if best is None:
                        lines.append(f"    - {sel.percept:15s} continuous model of {sel.n_values} values")
                    elif self.paper:
                        lines.append(f"    - {sel.percept:15s} continuous model of {sel.n_values} values; no concept "
                                     f"fit all data (best {best.name} at {best.likelihood:.0%})")
                    else:
                        lines.append(f"    - {sel.percept:15s} new model of {sel.n_values} values, posterior "
                                     f"{best.posterior:.2f}{beat}")
                else:
                    lines.append(
                        f"    - {sel.percept:15s} concept {sel.chosen} {best.name!r}, posterior {best.posterior:.2f}{beat}"
                    )
        for a in self.rejected_:
            lines.append(f"  rejected {a.demo_id or '?'}: {a.reason}")
        return "\n".join(lines)
