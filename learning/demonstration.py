"""Demonstration analysis: which belief changed, and what goes into the C and E sets.

Beliefs of W(tS) and W(tE) are matched by an assignment (scipy's `linear_sum_assignment`)
whose cost is the number of percepts that changed beyond their noise threshold, plus a
small term for how much they changed: the matching that explains the demonstration with
the fewest changes wins, so unmoved look-alike objects stay matched to themselves. The
changed belief B_delta is the matched pair whose percepts changed most (the sum of
||v_j(tE) - v_j(tS)|| / eps_j over changed percepts). For each changed percept its end
value goes to E; every percept of B_delta at tS goes to C (docs/design.md §2).

A demonstration is rejected, with its reason kept, when nothing changed, when two
beliefs changed about equally (which one was demonstrated is ambiguous), when the belief
counts differ (occlusion, merged blobs) or when the changed belief is incomplete or a
merged blob.
"""

import dataclasses
import types
from collections.abc import Mapping, Sequence

import numpy as np
import numpy.typing as npt
from scipy.optimize import linear_sum_assignment

from perception.percepts import BASE_PERCEPTS, PerceptSet
from perception.state import Belief, Demonstration

# Weight of the change magnitude in the matching cost: it only breaks ties between
# matchings with the same number of changed percepts.
_MAGNITUDE_WEIGHT = 1e-3
_MAGNITUDE_CAP = 100.0


@dataclasses.dataclass(frozen=True, eq=False)
class DemonstrationAnalysis:
    """What one demonstration contributes to learning, or why it contributes nothing.

    Attributes:
        demo_id, teacher, task: the demonstration's provenance.
        accepted: whether the demonstration is usable.
        reason: why it was rejected ("" when accepted).
        start_belief: B_delta at tS (None when rejected).
        end_belief: B_delta at tE (None when rejected).
        changed: the percepts of B_delta that changed beyond their noise threshold.
        criteria: C's contribution: every percept value of B_delta at tS.
        expectations: E's contribution: the end value of every changed percept.
        matches: the belief matching, as (start id, end id) pairs.
        change_scores: change score of every start belief (0 for unchanged ones).
        demonstration: the demonstration analysed.
    """

    demo_id: str
    teacher: str
    task: str
    accepted: bool
    reason: str = ""
    start_belief: Belief | None = None
    end_belief: Belief | None = None
    changed: tuple[str, ...] = ()
    criteria: Mapping[str, npt.NDArray[np.float64]] = dataclasses.field(default_factory=dict)
    expectations: Mapping[str, npt.NDArray[np.float64]] = dataclasses.field(default_factory=dict)
    matches: tuple[tuple[str, str], ...] = ()
    change_scores: Mapping[str, float] = dataclasses.field(default_factory=dict)
    demonstration: Demonstration | None = None

    def __post_init__(self) -> None:
        for name in ("criteria", "expectations", "change_scores"):
            object.__setattr__(self, name, types.MappingProxyType(dict(getattr(self, name))))


def analyse_demonstration(
    demo: Demonstration,
    percepts: PerceptSet = BASE_PERCEPTS,
    *,
    ambiguity_ratio: float = 0.8,
) -> DemonstrationAnalysis:
    """Find B_delta of a demonstration and its C and E contributions.

    Args:
        demo: the demonstration.
        percepts: the percept specifications (names, dimensions, noise thresholds).
        ambiguity_ratio: the demonstration is ambiguous when the second most changed belief
            changed at least this fraction as much as the most changed one.

    Returns:
        The analysis; `accepted` is False with a `reason` for unusable demonstrations.
    """
    if not 0.0 < ambiguity_ratio <= 1.0:
        raise ValueError(f"ambiguity_ratio={ambiguity_ratio!r} must be in (0, 1]")

    def reject(reason: str, **extra) -> DemonstrationAnalysis:
        return DemonstrationAnalysis(
            demo.id, demo.teacher, demo.task, accepted=False, reason=reason, demonstration=demo, **extra
        )

    start, end = demo.start.beliefs, demo.end.beliefs
    if not start or not end:
        which = "start" if not start else "end"
        return reject(f"the {which} world state has no beliefs (nothing was seen)")
    if len(start) != len(end):
        return reject(
            f"the start world state has {len(start)} beliefs and the end has {len(end)}: an object was "
            "occluded, merged with another or lost, so the change cannot be told apart"
        )
    names = [n for n in percepts if all(n in b.values for b in start) and all(n in b.values for b in end)]
    if not names:
        return reject("the beliefs share no percept of the percept set")

    changed_count, magnitude = _change_matrices(start, end, names, percepts)
    cost = changed_count + _MAGNITUDE_WEIGHT * np.minimum(magnitude, _MAGNITUDE_CAP).sum(axis=0)
    rows, cols = linear_sum_assignment(cost)
    matches = tuple((start[i].id, end[j].id) for i, j in zip(rows, cols))
    scores = np.array(
        [np.sum(np.where(magnitude[:, i, j] > 1.0, magnitude[:, i, j], 0.0)) for i, j in zip(rows, cols)]
    )
    change_scores = {start[i].id: float(s) for i, s in zip(rows, scores)}
    extra = {"matches": matches, "change_scores": change_scores}

    order = np.argsort(scores)[::-1]
    k = int(order[0])
    if scores[k] <= 0.0:
        return reject("no belief changed by more than the percepts' noise thresholds", **extra)
    if len(order) > 1 and scores[order[1]] >= ambiguity_ratio * scores[k]:
        k2 = int(order[1])
        return reject(
            f"two beliefs changed about equally ({start[rows[k]].id}: {scores[k]:.1f}, "
            f"{start[rows[k2]].id}: {scores[k2]:.1f}); which object was demonstrated is ambiguous",
            **extra,
        )
    i, j = int(rows[k]), int(cols[k])
    b_start, b_end = start[i], end[j]
    if b_start.merged or b_end.merged:
        return reject(f"the changed belief {b_start.id} is a merged blob of touching objects", **extra)
    missing = [n for n in percepts if n not in b_start.values or n not in b_end.values]
    if missing:
        return reject(f"the changed belief {b_start.id} lacks percepts {missing}", **extra)

    changed = tuple(n for idx, n in enumerate(names) if magnitude[idx, i, j] > 1.0)
    return DemonstrationAnalysis(
        demo.id,
        demo.teacher,
        demo.task,
        accepted=True,
        start_belief=b_start,
        end_belief=b_end,
        changed=changed,
        criteria={n: b_start.values[n] for n in percepts},
        expectations={n: b_end.values[n] for n in changed},
        demonstration=demo,
        **extra,
    )


def _change_matrices(
    start: Sequence[Belief], end: Sequence[Belief], names: Sequence[str], percepts: PerceptSet
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """Number of changed percepts per (start, end) pair, and ||dv_j|| / eps_j per percept.

    Returns:
        (changed, magnitude): changed of shape (n_start, n_end); magnitude of shape
        (n_percepts, n_start, n_end).
    """
    magnitude = np.empty((len(names), len(start), len(end)))
    for idx, name in enumerate(names):
        S = np.stack([b.values[name] for b in start])
        E = np.stack([b.values[name] for b in end])
        magnitude[idx] = np.linalg.norm(S[:, None, :] - E[None, :, :], axis=2) / percepts[name].eps
    return (magnitude > 1.0).sum(axis=0).astype(float), magnitude


def analyse_demonstrations(
    demos: Sequence[Demonstration], percepts: PerceptSet = BASE_PERCEPTS, *, ambiguity_ratio: float = 0.8
) -> list[DemonstrationAnalysis]:
    """`analyse_demonstration` for each demonstration, in order."""
    return [analyse_demonstration(d, percepts, ambiguity_ratio=ambiguity_ratio) for d in demos]
