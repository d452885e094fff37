"""Select: the beliefs that satisfy hC and do not yet satisfy hE are the work; every other
belief is skipped with the term that rejected it. For grading, the true work (the task's
true predicate) and the part of it the goal did not select."""

import math
from collections.abc import Sequence
from typing import Any

from pydrake.systems.framework import Context

from executor.execution.results import Skipped
from executor.execution.tracks import Track
from executor.world.diagram import World
from executor.world.tasks import in_task, satisfies
from learning.goal import CRITERION, GoalEvaluation, GoalTerm, TaskGoal


def select_work(
    goal: TaskGoal, tracks: list[Track]
) -> tuple[list[Track], list[Skipped]]:
    """The work: beliefs satisfying hC and not yet hE, in the order of `tracks`
    (`order.nearest_first` orders it); every other belief skipped, with why."""
    work, skipped = [], []
    for track in tracks:
        belief = track.belief
        criteria = goal.evaluate_criteria(belief)
        if belief.merged:
            skipped.append(Skipped(belief.id, track.truth, "perception merged it with a touching object"))
        elif not criteria.satisfied:
            skipped.append(Skipped(belief.id, track.truth, f"not in the task: {rejection(goal.criteria, criteria)}"))
        elif goal.evaluate_expectations(belief).satisfied:
            skipped.append(Skipped(belief.id, track.truth, "already satisfies hE"))
        else:
            work.append(track)
    return work, skipped


def rejection(terms: Sequence[GoalTerm], evaluation: GoalEvaluation) -> str:
    """Which terms of hC (or hE) reject a belief, each with the concept it is and the
    belief's margin r there, e.g. "hC fails on height (concept c3 'marker or book', r = 1.62)"."""
    by_percept = {t.percept: t for t in terms}
    parts = []
    for result in evaluation.terms:
        if result.member:
            continue
        term = by_percept[result.percept]
        what = ("continuous model" if term.concept_id is None
                else f"concept {term.concept_id}" + (f" {term.label!r}" if term.label else ""))
        margin = "percept missing" if not math.isfinite(result.margin) else f"r = {result.margin:.2f}"
        parts.append(f"{result.percept} ({what}, {margin})")
    role = "hC" if terms and terms[0].role == CRITERION else "hE"
    return f"{role} fails on " + ", ".join(parts)


def true_work(world: World, context: Context, task: Any) -> frozenset[str]:
    """Ground truth, for grading: the objects the task's true predicate wants moved now
    (they qualify, lie at the task's source and are not yet in its target region)."""
    scenario, shelf = world.scenario, world.shelf_pose(context)
    return frozenset(t.name for t in world.object_truths(context)
                     if in_task(t, task, scenario, shelf) and not satisfies(t, task, scenario, shelf))


def missed_work(
    goal: TaskGoal, wanted: frozenset[str], work: Sequence[Track], tracks: Sequence[Track],
    skipped: Sequence[Skipped],
) -> list[tuple[Track | None, str, str, tuple[str, ...]]]:
    """The true work the goal did not select: its track (None when no belief answers to
    it), its name, why it was not selected and the percepts of the hC terms that rejected
    it, in the order of the names."""
    selected = {t.truth for t in work}
    track_of = {t.truth: t for t in tracks if t.truth is not None}
    reason_of = {s.truth: s.reason for s in skipped if s.truth is not None}
    missed = []
    for name in sorted(wanted - selected):
        track = track_of.get(name)
        if track is None:
            missed.append((None, name, "perception did not see it (hidden, or merged with a touching object)", ()))
            continue
        rejected = () if track.belief.merged else goal.evaluate_criteria(track.belief).failed
        missed.append((track, name, reason_of[name], tuple(rejected)))
    return missed
