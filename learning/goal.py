"""The task goal: hC, the conjunction of criteria models, and hE, of expectation models.

A belief is in the task iff it satisfies hC; a moved belief achieves the task iff it
satisfies hE (docs/design.md §2). Each term is a PCA model of one base percept: either a grounded
concept from the library (`concept_id` set) or a continuous model learned for this task.
"""

import dataclasses
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from learning.model import PerceptModel
from perception.files import DataFormatError, check_keys, check_str, read_json, write_json_atomic
from perception.state import Belief

CRITERION = "criterion"
EXPECTATION = "expectation"
ROLES = (CRITERION, EXPECTATION)
# The ids of the percepts' general concepts ("any:width"): see learning.concepts.
GENERAL_PREFIX = "any:"

GOAL_FORMAT = "grounded-goals.goal"
GOAL_VERSION = 1


@dataclasses.dataclass(frozen=True, eq=False)
class GoalTerm:
    """One conjunct of hC or hE.

    Attributes:
        percept: the base percept the model is over.
        role: "criterion" (part of hC) or "expectation" (part of hE).
        model: the fitted PCA model.
        concept_id: the library concept used, or None for a continuous model of this task.
        label: the concept's label, when it has one.
    """

    percept: str
    role: str
    model: PerceptModel
    concept_id: str | None = None
    label: str | None = None

    def __post_init__(self) -> None:
        if self.role not in ROLES:
            raise ValueError(f"role={self.role!r} must be one of {ROLES}")

    @property
    def is_general(self) -> bool:
        """Whether the term is its percept's general concept ("any width", "anywhere"): it
        holds every value the robot has seen, so it says nothing of where or which."""
        return self.concept_id is not None and self.concept_id.startswith(GENERAL_PREFIX)

    @property
    def describe(self) -> str:
        if self.concept_id is None:
            return f"{self.percept}: continuous model (n={self.model.n_samples_})"
        name = f" {self.label!r}" if self.label else ""
        return f"{self.percept}: concept {self.concept_id}{name}"

    def to_json(self) -> dict[str, Any]:
        return {
            "percept": self.percept,
            "role": self.role,
            "concept_id": self.concept_id,
            "label": self.label,
            "model": self.model.to_json(),
        }

    @classmethod
    def from_json(cls, data: Any, *, where: str) -> "GoalTerm":
        check_keys(data, where, required=("percept", "role", "model"), optional=("concept_id", "label"))
        role = check_str(data["role"], f"{where}.role")
        if role not in ROLES:
            raise DataFormatError(f"{where}.role", f"expected one of {ROLES}, got {role!r}")
        concept_id = data.get("concept_id")
        label = data.get("label")
        return cls(
            percept=check_str(data["percept"], f"{where}.percept"),
            role=role,
            model=PerceptModel.from_json(data["model"], where=f"{where}.model"),
            concept_id=None if concept_id is None else check_str(concept_id, f"{where}.concept_id"),
            label=None if label is None else check_str(label, f"{where}.label"),
        )


@dataclasses.dataclass(frozen=True)
class TermResult:
    """One term evaluated on one belief."""

    percept: str
    concept_id: str | None
    member: bool
    activation: float
    margin: float


@dataclasses.dataclass(frozen=True)
class GoalEvaluation:
    """A belief evaluated against hC or hE.

    Attributes:
        satisfied: every term is satisfied.
        terms: per-term membership, activation and margin.
        failed: the percepts whose terms are not satisfied (or missing from the belief).
        margin: max over terms and components of |v'_i| / tau_i (the graded verdict's r);
            inf when a percept is missing.
        activation: the mean activation over terms (0 when not satisfied).
    """

    satisfied: bool
    terms: tuple[TermResult, ...]
    failed: tuple[str, ...]
    margin: float
    activation: float


@dataclasses.dataclass(frozen=True, eq=False)
class TaskGoal:
    """A learned goal: hC and hE.

    Attributes:
        task: the task's name.
        criteria: the terms of hC.
        expectations: the terms of hE.
        n_demonstrations: how many demonstrations it was learned from.
        teachers: who gave them.
    """

    task: str
    criteria: tuple[GoalTerm, ...]
    expectations: tuple[GoalTerm, ...]
    n_demonstrations: int = 0
    teachers: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "criteria", tuple(self.criteria))
        object.__setattr__(self, "expectations", tuple(self.expectations))
        object.__setattr__(self, "teachers", tuple(self.teachers))

    @staticmethod
    def _evaluate(terms: Sequence[GoalTerm], belief: Belief) -> GoalEvaluation:
        results, failed = [], []
        for t in terms:
            if t.percept not in belief.values:
                failed.append(t.percept)
                results.append(TermResult(t.percept, t.concept_id, False, 0.0, float("inf")))
                continue
            v = belief.values[t.percept]
            member, activation = t.model.evaluate(v)
            margin = t.model.margin(v)
            results.append(TermResult(t.percept, t.concept_id, bool(member), activation, margin))
            if not member:
                failed.append(t.percept)
        satisfied = not failed
        return GoalEvaluation(
            satisfied=satisfied,
            terms=tuple(results),
            failed=tuple(failed),
            margin=max((r.margin for r in results), default=0.0),
            activation=float(np.mean([r.activation for r in results])) if results and satisfied else 0.0,
        )

    def evaluate_criteria(self, belief: Belief) -> GoalEvaluation:
        """hC on a belief: is the object part of the task?"""
        return self._evaluate(self.criteria, belief)

    def evaluate_expectations(self, belief: Belief) -> GoalEvaluation:
        """hE on a belief: does the object satisfy what the task expects at the end?"""
        return self._evaluate(self.expectations, belief)

    def criteria_members(self, values: Mapping[str, npt.NDArray[np.float64]]) -> npt.NDArray[np.bool_]:
        """hC on a batch: values[percept] has shape (k, m); returns shape (k,)."""
        return _batch_members(self.criteria, values)

    def expectation_members(self, values: Mapping[str, npt.NDArray[np.float64]]) -> npt.NDArray[np.bool_]:
        """hE on a batch: values[percept] has shape (k, m); returns shape (k,)."""
        return _batch_members(self.expectations, values)

    def term(self, role: str, percept: str) -> GoalTerm:
        for t in self.criteria if role == CRITERION else self.expectations:
            if t.percept == percept:
                return t
        raise KeyError(f"the goal of {self.task!r} has no {role} on {percept!r}")

    def summary(self) -> str:
        lines = [f"Goal of {self.task} (from {self.n_demonstrations} demonstrations)"]
        lines.append("  criteria hC (which objects):")
        lines += [f"    - {t.describe}" for t in self.criteria] or ["    (none)"]
        lines.append("  expectations hE (what must hold at the end):")
        lines += [f"    - {t.describe}" for t in self.expectations] or ["    (none)"]
        return "\n".join(lines)

    def to_json(self) -> dict[str, Any]:
        return {
            "format": GOAL_FORMAT,
            "version": GOAL_VERSION,
            "task": self.task,
            "n_demonstrations": self.n_demonstrations,
            "teachers": list(self.teachers),
            "criteria": [t.to_json() for t in self.criteria],
            "expectations": [t.to_json() for t in self.expectations],
        }

    @classmethod
    def from_json(cls, data: Any) -> "TaskGoal":
        check_keys(
            data,
            "",
            required=("format", "version", "task", "criteria", "expectations"),
            optional=("n_demonstrations", "teachers", "selections", "rejected", "coverage", "questions"),
        )
        if data["format"] != GOAL_FORMAT:
            raise DataFormatError("format", f"expected {GOAL_FORMAT!r}, got {data['format']!r}")
        if data["version"] != GOAL_VERSION:
            raise DataFormatError("version", f"this program reads version {GOAL_VERSION}, got {data['version']!r}")
        terms = {}
        for key, role in (("criteria", CRITERION), ("expectations", EXPECTATION)):
            if not isinstance(data[key], list):
                raise DataFormatError(key, "expected a list of terms")
            terms[key] = tuple(GoalTerm.from_json(t, where=f"{key}[{i}]") for i, t in enumerate(data[key]))
            for i, t in enumerate(terms[key]):
                if t.role != role:
                    raise DataFormatError(f"{key}[{i}].role", f"expected {role!r}, got {t.role!r}")
        n = data.get("n_demonstrations", 0)
        if isinstance(n, bool) or not isinstance(n, int) or n < 0:
            raise DataFormatError("n_demonstrations", f"expected an integer >= 0, got {n!r}")
        teachers = data.get("teachers", [])
        if not isinstance(teachers, list) or not all(isinstance(t, str) for t in teachers):
            raise DataFormatError("teachers", f"expected a list of names, got {teachers!r:.60}")
        return cls(
            task=check_str(data["task"], "task"),
            criteria=terms["criteria"],
            expectations=terms["expectations"],
            n_demonstrations=n,
            teachers=tuple(teachers),
        )

    def save(self, path, **extra: Any):
        """Write the goal atomically; `extra` adds keys (e.g. the selections) for readers."""
        return write_json_atomic(path, {**self.to_json(), **extra})

    @classmethod
    def load(cls, path) -> "TaskGoal":
        data = read_json(path, what="goal")
        try:
            return cls.from_json(data)
        except DataFormatError as err:
            raise err.with_path(path) from None


def _batch_members(terms: Sequence[GoalTerm], values: Mapping[str, npt.NDArray[np.float64]]) -> npt.NDArray[np.bool_]:
    k = len(next(iter(values.values()))) if values else 0
    members = np.ones(k, dtype=bool)
    for t in terms:
        members &= t.model.membership(values[t.percept]).astype(bool)
    return members
