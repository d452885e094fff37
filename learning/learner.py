"""Learning a task goal from demonstrations, with or without a concept library (eq. 5).

Without a library, hC is the conjunction of PCA models of every percept of B_delta at tS
and hE of the percepts that changed. With a library, each base percept p_j of C or E is
first offered the grounded concepts derived from it (any earlier task, any role):

- likelihood P(D|p'): the fraction of this task's demonstrations consistent with p'
  (criterion: the start belief activates p'; expectation: the end belief does);
- version space V: the candidates whose likelihood reaches `consistency_tolerance`
  (1.0, the paper's "maximal consistency", by default);
- prior P(p') proportional to 1 / volume(p'): the more specific concept is preferred,
  being the most conservative;
- posterior P(p'|D) proportional to P(D|p') P(p') over V, ranked and exposed.

The top-ranked p' in V replaces p_j in the hypothesis; when V is empty, the continuous
model of p_j is the fallback and is grounded as a new concept after the task.

Beyond the paper, when V is empty but a concept holds most of the task's values (at
least `extension_support` of them), that concept is extended to hold them all: the
smallest box in its own PCA frame around its region and the new values (the minimal
generalisation of version-space learning, `PerceptModel.extended`). Of several such
concepts the extension with the smallest region wins, as the prior prefers; for an
expectation it must stay informative. T2's "left side of the table", learned from where
its tea bags started, ends 6 cm short of the shelf; T5's teachers set objects down
nearer, and with the extension one such spot grows the concept instead of replacing it
with a continuous model of the first few spots. The extension is grounded as a new
concept, a generalisation of the one it grew from.

Beyond the paper, each percept's general concept ("any width", "any colour": every value
the library has observed) is a candidate too. Being the least specific, it wins only when
no grounded concept holds the task's values, as for T5's objects of every kind, whose
sizes and colours no single earlier concept spans; the paper would fit a continuous model
to the first few values instead, which rejects the kinds not yet demonstrated. A grounded
concept that rejects almost nothing observed gives way to it as a criterion too (see
`min_informativeness`).
"""

import dataclasses
import inspect
import math
import numbers
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from learning.concepts import DEFAULT_UNINFORMATIVE, GENERAL_PREFIX, Concept, ConceptLibrary
from learning.demonstration import DemonstrationAnalysis, analyse_demonstration
from learning.goal import CRITERION, EXPECTATION, GoalTerm, TaskGoal
from learning.model import DEFAULT_C, PerceptModel
from perception.percepts import BASE_PERCEPTS, PerceptSet
from perception.state import Demonstration


@dataclasses.dataclass(frozen=True)
class CandidateScore:
    """One library concept scored as a candidate for a percept of the task.

    Attributes:
        concept_id: the concept.
        name: its label (or id).
        likelihood: P(D|p'), the fraction of demonstrations consistent with it.
        log_prior: log P(p') (normalised over the candidates; larger = more specific).
        posterior: P(p'|D) within the version space (0 outside it).
        in_version_space: whether it reached the consistency tolerance (and is informative
            enough).
        informativeness: the share of observed values the concept rejects (None when the
            library has observed nothing).
    """

    concept_id: str
    name: str
    likelihood: float
    log_prior: float
    posterior: float
    in_version_space: bool
    informativeness: float | None = None


@dataclasses.dataclass(frozen=True)
class Selection:
    """How one percept of the task was modelled.

    Attributes:
        percept: the base percept.
        role: "criterion" or "expectation".
        candidates: the library's candidates, best first (version space first, by
            posterior; then the rest by likelihood).
        chosen: the concept used, or None when none was consistent.
        n_values: how many demonstration values the choice was made on.
        extended: when no concept was consistent, the one extended to hold the values
            (None: the continuous model was the fallback).
    """

    percept: str
    role: str
    candidates: tuple[CandidateScore, ...]
    chosen: str | None
    n_values: int
    extended: str | None = None

    @property
    def fallback(self) -> bool:
        """Whether the continuous model of the percept was used."""
        return self.chosen is None and self.extended is None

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


def _logsumexp(x: npt.NDArray[np.float64]) -> float:
    # numpy's own: scipy.special.logsumexp costs ~100 us a call in array-API dispatch, which
    # dominated learning curves.
    top = float(np.max(x))
    return top + float(np.log(np.sum(np.exp(x - top)))) if np.isfinite(top) else top


class NoUsableDemonstrationsError(ValueError):
    """Every demonstration was rejected (the reasons are in `rejected`)."""

    def __init__(self, task: str, rejected: Sequence[DemonstrationAnalysis]) -> None:
        self.rejected = list(rejected)
        counts: dict[str, int] = {}
        for a in rejected:
            counts[a.reason] = counts.get(a.reason, 0) + 1
        reasons = "; ".join(f"{n} x {r}" for r, n in sorted(counts.items(), key=lambda x: -x[1])[:3])
        total = len(rejected)
        super().__init__(
            f"task {task!r}: none of the {total} demonstrations is usable"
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
        consistency_tolerance: a candidate is in the version space when P(D|p') reaches
            this (1.0: consistent with every demonstration, as in the paper).
        expectation_support: a percept enters E when it changed in at least this share of
            the usable demonstrations.
        min_informativeness: as an expectation, a concept that rejects less than this share
            of the values the library has observed ("anywhere on the table") stays out of
            the version space: objects satisfy it before they are moved, so it cannot be
            what a demonstration changed (the paper's stated future work on concepts that
            are matched too easily). As a criterion "objects anywhere" is fine, but such a
            concept says it less plainly than its percept's general concept ("anywhere"),
            and where it does reject, it rejects what the earlier task happened not to show
            (T1's markers came in "green or red or blue": T5's orange pill bottle is no
            less an object); it gives way to the general concept, or, without general
            concepts, is kept. 0 keeps every concept, as the paper did.
        ambiguity_ratio: see `analyse_demonstration`.
        general_concepts: also offer each percept's general concept (`ConceptLibrary.general`)
            as a candidate; False learns as the paper did.
        extension_support: when no concept is consistent, extend one that holds at least
            this share of the values (see the module docstring); None never extends, as
            the paper did.

    Attributes (after `fit`):
        goal_: the learned TaskGoal.
        analyses_: every demonstration's analysis, in order.
        rejected_: the rejected analyses (each with its reason).
        selections_: how each percept of C and E was modelled, with ranked candidates.
        table_: the usable demonstrations stacked per percept.
        task_: the task's name.
    """

    def __init__(
        self,
        *,
        percepts: PerceptSet = BASE_PERCEPTS,
        library: ConceptLibrary | None = None,
        c: float = DEFAULT_C,
        sigma_floor_scale: float = 1.0,
        consistency_tolerance: float = 1.0,
        expectation_support: float = 0.5,
        min_informativeness: float = DEFAULT_UNINFORMATIVE,
        ambiguity_ratio: float = 0.8,
        general_concepts: bool = True,
        extension_support: float | None = 0.5,
    ) -> None:
        self.percepts = percepts
        self.library = library
        self.c = c
        self.sigma_floor_scale = sigma_floor_scale
        self.consistency_tolerance = consistency_tolerance
        self.expectation_support = expectation_support
        self.min_informativeness = min_informativeness
        self.ambiguity_ratio = ambiguity_ratio
        self.general_concepts = general_concepts
        self.extension_support = extension_support

    def clone(self, **changes: object) -> "GoalLearner":
        """An unfitted learner with this one's parameters, `changes` applied."""
        names = [n for n in inspect.signature(GoalLearner.__init__).parameters if n != "self"]
        unknown = set(changes) - set(names)
        if unknown:
            raise TypeError(f"GoalLearner has no parameters {sorted(unknown)}")
        return GoalLearner(**{**{n: getattr(self, n) for n in names}, **changes})

    def _validate_params(self) -> None:
        def positive(name: str, value: object, *, upper: float | None = None, allow_zero: bool = False) -> None:
            ok = isinstance(value, numbers.Real) and not isinstance(value, bool) and math.isfinite(value)
            ok = ok and (value >= 0 if allow_zero else value > 0) and (upper is None or value <= upper)
            if not ok:
                bound = f"in {'[0' if allow_zero else '(0'}, {upper}]" if upper is not None else "> 0"
                raise ValueError(f"{name}={value!r} must be a finite number {bound}")

        positive("c", self.c)
        positive("sigma_floor_scale", self.sigma_floor_scale)
        positive("consistency_tolerance", self.consistency_tolerance, upper=1.0)
        positive("expectation_support", self.expectation_support, upper=1.0)
        positive("ambiguity_ratio", self.ambiguity_ratio, upper=1.0)
        positive("min_informativeness", self.min_informativeness, upper=1.0, allow_zero=True)
        if self.extension_support is not None:
            positive("extension_support", self.extension_support, upper=1.0)
        if not isinstance(self.general_concepts, bool):
            raise ValueError(f"general_concepts={self.general_concepts!r} must be True or False")
        if not isinstance(self.percepts, PerceptSet):
            raise ValueError(f"percepts={self.percepts!r} must be a PerceptSet")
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
        """Per-fit state: each percept's candidates and each candidate's informativeness
        (computed once, since neither depends on the task's demonstrations)."""
        library = self.library
        self._candidates: dict[str, list[Concept]] = {}
        self._informativeness: dict[str, float | None] = {}
        if library is None:
            return
        for name in self.percepts:
            found = library.candidates(name)
            general = library.general(name) if self.general_concepts else None
            self._candidates[name] = found + ([general] if general is not None else [])
            self._informativeness.update({c.id: library.informativeness(c) for c in self._candidates[name]})

    def _fit_table(self, table: DemonstrationTable) -> tuple[TaskGoal, list[Selection]]:
        """The goal and selections for the usable demonstrations in `table`."""
        n = len(table)
        criteria, expectations, selections = [], [], []
        for name in self.percepts:
            term, sel = self._model_term(name, CRITERION, table.start[name])
            criteria.append(term)
            selections.append(sel)
        for name in self.percepts:
            mask = table.changed[name]
            if mask.sum() == 0 or mask.sum() < self.expectation_support * n:
                continue
            term, sel = self._model_term(name, EXPECTATION, table.end[name][mask])
            expectations.append(term)
            selections.append(sel)
        teachers = tuple(sorted({a.teacher for a in table.analyses if a.teacher}))
        goal = TaskGoal(self.task_, tuple(criteria), tuple(expectations), n_demonstrations=n, teachers=teachers)
        return goal, selections

    def _model_term(self, percept: str, role: str, X: npt.NDArray[np.float64]) -> tuple[GoalTerm, Selection]:
        candidates = self._candidates.get(percept, [])
        scores = self._score_candidates(candidates, X, role=role) if candidates else []
        chosen = next((s for s in scores if s.in_version_space), None)
        selection = Selection(percept, role, tuple(scores), None if chosen is None else chosen.concept_id, len(X))
        if chosen is not None:
            concept = next(c for c in candidates if c.id == chosen.concept_id)
            return GoalTerm(percept, role, concept.model, concept.id, concept.name), selection
        eps = self.percepts[percept].eps
        extension = self._extension(candidates, scores, X, role=role, pad=eps)
        if extension is not None:
            concept, model = extension
            return GoalTerm(percept, role, model), dataclasses.replace(selection, extended=concept.id)
        model = PerceptModel(c=self.c, sigma_floor=self.sigma_floor_scale * eps / self.c).fit(X)
        return GoalTerm(percept, role, model), selection

    def _extension(
        self,
        candidates: Sequence[Concept],
        scores: Sequence[CandidateScore],
        X: npt.NDArray[np.float64],
        *,
        role: str,
        pad: float,
    ) -> tuple[Concept, PerceptModel] | None:
        """The concept to extend and its extension to the values X, or None."""
        if self.extension_support is None or self.library is None:
            return None
        by_id = {c.id: c for c in candidates}
        best: tuple[Concept, PerceptModel] | None = None
        for score in scores:
            concept = by_id[score.concept_id]
            if score.likelihood < self.extension_support - 1e-12 or concept.id.startswith(GENERAL_PREFIX):
                continue
            # What would give way to the general concept, or stay out of the version space,
            # is not grown either.
            info = score.informativeness
            if info is not None and info < self.min_informativeness and (role == EXPECTATION or self.general_concepts):
                continue
            model = concept.model.extended(X, pad=pad)
            if role == EXPECTATION:
                # An extension that holds nearly everything cannot be what a
                # demonstration changed, whatever it grew from.
                rejected = self.library.rejected_share(concept.base_percept, model)
                if rejected is not None and rejected < self.min_informativeness:
                    continue
            if best is None or model.log_volume() < best[1].log_volume():
                best = (concept, model)
        return best

    def _score_candidates(
        self, candidates: Sequence[Concept], X: npt.NDArray[np.float64], *, role: str = CRITERION
    ) -> list[CandidateScore]:
        likelihood = np.array([np.mean(c.model.membership(X)) for c in candidates])
        log_volume = np.array([c.model.log_volume() for c in candidates])
        log_prior = -log_volume - _logsumexp(-log_volume)
        known = getattr(self, "_informativeness", {})
        informativeness = [known.get(c.id) for c in candidates]
        # As a criterion, an uninformative concept gives way to the general one (see
        # `min_informativeness`), which is itself always a criterion candidate.
        informative = np.array([
            i is None or i >= self.min_informativeness
            or (role == CRITERION and (not self.general_concepts or c.id.startswith(GENERAL_PREFIX)))
            for c, i in zip(candidates, informativeness)
        ])
        in_v = (likelihood >= self.consistency_tolerance - 1e-12) & informative
        posterior = np.zeros(len(candidates))
        if in_v.any():
            log_post = np.where(in_v, np.log(np.maximum(likelihood, 1e-300)) + log_prior, -np.inf)
            posterior = np.exp(log_post - _logsumexp(log_post[in_v]))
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
                float(likelihood[k]),
                float(log_prior[k]),
                float(posterior[k]),
                bool(in_v[k]),
                informativeness[k],
            )
            for k in order
        ]

    def _check_fitted(self) -> None:
        if not hasattr(self, "goal_"):
            raise RuntimeError("this GoalLearner is not fitted yet; call fit(demonstrations) first")

    def ground(self, library: ConceptLibrary | None = None) -> list[Concept]:
        """Ground the goal's continuous models into `library` (default: the learner's).

        Every term that fell back to a continuous model becomes a new concept; concepts the
        goal used record this task in `used_by`; the beliefs of every demonstration join
        the library's observed values. `goal_` is updated to refer to the new concepts.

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

        def grounded(term: GoalTerm) -> GoalTerm:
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
        states = [s for a in self.analyses_ if a.demonstration is not None for s in (a.demonstration.start, a.demonstration.end)]
        library.observe(states)
        return new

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
                if sel.extended is not None:
                    grown = next(c for c in sel.candidates if c.concept_id == sel.extended)
                    lines.append(
                        f"    - {sel.percept:15s} concept {grown.concept_id} {grown.name!r} extended to hold all "
                        f"{sel.n_values} values (it held {grown.likelihood:.0%}; no concept held them all)"
                    )
                    continue
                if sel.chosen is None:
                    beaten = ""
                    if sel.candidates:
                        best = sel.candidates[0]
                        holding = [c.name for c in sel.candidates if c.likelihood >= self.consistency_tolerance - 1e-12]
                        beaten = (f"; the concepts that hold its values ({', '.join(holding)}) reject almost nothing, "
                                  "so none can be what a demonstration changed" if holding else
                                  f"; no concept fit all data (best {best.name} at {best.likelihood:.0%})")
                    lines.append(f"    - {sel.percept:15s} continuous model of {sel.n_values} values{beaten}")
                    continue
                best = sel.candidates[0]
                others = ", ".join(f"{c.name} (P(D)={c.likelihood:.2f})" for c in sel.candidates[1:4])
                lines.append(
                    f"    - {sel.percept:15s} concept {best.concept_id} {best.name!r}, posterior {best.posterior:.2f}"
                    + (f"; beat {others}" if others else "")
                )
        for a in self.rejected_:
            lines.append(f"  rejected {a.demo_id or '?'}: {a.reason}")
        return "\n".join(lines)
