"""Coverage (paper Table I) and learning curves (paper Fig. 5).

Coverage of a goal on a task's data: the fraction of its usable demonstrations whose
start belief satisfies hC and whose end belief satisfies hE. A learning curve is the
coverage of all of a task's data against the number n of demonstrations learned from,
averaged over K random orderings (the paper: 20), with or without a concept library.
"""

import dataclasses
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from learning.concepts import ConceptLibrary
from learning.demonstration import DemonstrationAnalysis, analyse_demonstrations
from learning.goal import TaskGoal
from learning.learner import DemonstrationTable, GoalLearner
from perception.state import Demonstration


def coverage_of_table(goal: TaskGoal, table: DemonstrationTable) -> float:
    """Coverage of `goal` on the stacked usable demonstrations."""
    if len(table) == 0:
        raise ValueError("coverage needs at least one usable demonstration")
    ok = goal.criteria_members(table.start) & goal.expectation_members(table.end)
    return float(np.mean(ok))


def coverage(
    goal: TaskGoal, demonstrations: Sequence[Demonstration | DemonstrationAnalysis], *, learner: GoalLearner | None = None
) -> float:
    """Coverage of `goal` on demonstrations (rejected ones do not count).

    Args:
        goal: the goal to check.
        demonstrations: demonstrations or their analyses.
        learner: supplies the percept set and analysis parameters (default GoalLearner()).
    """
    learner = learner or GoalLearner()
    analyses = _as_analyses(demonstrations, learner)
    return coverage_of_table(goal, DemonstrationTable.from_analyses(analyses, learner.percepts))


def _as_analyses(
    demonstrations: Sequence[Demonstration | DemonstrationAnalysis], learner: GoalLearner
) -> list[DemonstrationAnalysis]:
    todo = [d for d in demonstrations if not isinstance(d, DemonstrationAnalysis)]
    done = iter(analyse_demonstrations(todo, learner.percepts, ambiguity_ratio=learner.ambiguity_ratio))
    return [d if isinstance(d, DemonstrationAnalysis) else next(done) for d in demonstrations]


@dataclasses.dataclass(frozen=True, eq=False)
class LearningCurve:
    """Coverage of all data against the number of demonstrations learned from.

    Attributes:
        n: the numbers of demonstrations, shape (k,).
        coverage: mean coverage over orderings, shape (k,).
        per_ordering: coverage per ordering, shape (orderings, k).
        orderings: K.
        seed: the seed of the orderings.
    """

    n: npt.NDArray[np.int_]
    coverage: npt.NDArray[np.float64]
    per_ordering: npt.NDArray[np.float64]
    orderings: int
    seed: int

    def to_json(self) -> dict:
        return {
            "n": self.n.tolist(),
            "coverage": self.coverage.tolist(),
            "orderings": self.orderings,
            "seed": self.seed,
        }


def learning_curve(
    demonstrations: Sequence[Demonstration | DemonstrationAnalysis],
    *,
    library: ConceptLibrary | None = None,
    orderings: int = 20,
    seed: int = 0,
    n_values: Sequence[int] | None = None,
    learner: GoalLearner | None = None,
) -> LearningCurve:
    """Coverage of all usable demonstrations when learning from the first n of a random
    ordering, averaged over `orderings` orderings.

    Args:
        demonstrations: the task's demonstrations (or analyses).
        library: concepts for transfer; None learns with continuous models only.
        orderings: K, the number of random orderings.
        seed: seed of the orderings (the same seed gives the same curve).
        n_values: the n to evaluate (default 1 .. number of usable demonstrations).
        learner: a learner whose parameters to use (its library is replaced by `library`).
    """
    if isinstance(orderings, bool) or not isinstance(orderings, int) or orderings < 1:
        raise ValueError(f"orderings={orderings!r} must be an integer >= 1")
    learner = (learner or GoalLearner()).clone(library=library)
    learner._validate_params()
    learner._prepare()
    analyses = _as_analyses(demonstrations, learner)
    table = DemonstrationTable.from_analyses(analyses, learner.percepts)
    total = len(table)
    if total == 0:
        raise ValueError("a learning curve needs at least one usable demonstration")
    ns = np.arange(1, total + 1) if n_values is None else np.asarray(sorted(set(n_values)), dtype=int)
    if ns.size == 0 or ns[0] < 1 or ns[-1] > total:
        raise ValueError(f"n_values must lie in [1, {total}], got {list(ns)}")
    learner.task_ = next((a.task for a in table.analyses if a.task), "task")
    rng = np.random.default_rng(seed)
    result = np.empty((orderings, len(ns)))
    for k in range(orderings):
        order = rng.permutation(total)
        for col, n in enumerate(ns):
            goal, _ = learner._fit_table(table.subset(order[:n]))
            result[k, col] = coverage_of_table(goal, table)
    return LearningCurve(n=ns, coverage=result.mean(axis=0), per_ordering=result, orderings=orderings, seed=seed)


def learning_curves_by_teacher(
    demonstrations: Sequence[Demonstration | DemonstrationAnalysis],
    *,
    library: ConceptLibrary | None = None,
    orderings: int = 20,
    seed: int = 0,
    learner: GoalLearner | None = None,
) -> dict[str, LearningCurve]:
    """One learning curve per teacher, each on that teacher's demonstrations alone."""
    learner = learner or GoalLearner()
    analyses = _as_analyses(demonstrations, learner)
    teachers = sorted({a.teacher for a in analyses if a.accepted})
    return {
        t: learning_curve(
            [a for a in analyses if a.teacher == t], library=library, orderings=orderings, seed=seed, learner=learner
        )
        for t in teachers
    }
