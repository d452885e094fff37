"""Verify: after the objects settle, perceive again and grade each selected object, and
each object of the true work the goal did not select, against the learned goal (margin r)
and the task's true predicate (signed distance d); find the other objects that moved."""

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt
from pydrake.systems.framework import Context

from executor.execution.params import ExecutionFailure
from executor.execution.perceive import perceive
from executor.execution.results import Disturbance, ObjectResult
from executor.execution.simulate import settle
from executor.execution.state import Execution, Outcome
from executor.execution.tracks import Track, match_tracks
from executor.execution.verdicts import SUCCESSES, learned_verdict, true_verdict
from executor.world.diagram import World
from executor.world.layout import room_in_region
from executor.world.tasks import target_signed_distance
from perception.state import Belief

FloatArray = npt.NDArray[np.float64]


def verify(
    run: Execution,
    work: list[Track],
    missed: Sequence[tuple[Track | None, str, str, tuple[str, ...]]],
    tracks: list[Track],
    outcomes: dict[str, Outcome],
    start_poses: dict[str, FloatArray],
    wanted: frozenset[str],
) -> tuple[list[ObjectResult], list[Disturbance], int]:
    """Let everything settle, perceive again, grade each selected object and each object of
    the true work that was not selected against the learned goal and the true predicate,
    and find the other objects that moved."""
    world, params = run.world, run.params
    settle(run)
    unseen = None
    try:
        state = perceive(run)
        match_tracks(tracks, state, gate=0.08)
    except ExecutionFailure as err:
        unseen = err.reason
        for track in tracks:
            track.belief = None
    true_shelf = world.shelf_pose(run.context)
    truths = {t.name: t for t in world.object_truths(run.context)}

    def grade(belief: Belief | None, name: str | None) -> tuple[float | None, str, float | None, str]:
        margin = None if belief is None else float(run.goal.evaluate_expectations(belief).margin)
        d = None
        if name is not None and name in truths:
            d = target_signed_distance(truths[name], run.task_spec, world.scenario, true_shelf)
            d = float(d) if math.isfinite(d) else None
        return margin, learned_verdict(margin, params.thresholds), d, true_verdict(d, params.thresholds)

    results = []
    for track in work:
        outcome = outcomes[track.id]
        margin, v_learned, d, v_true = grade(track.belief, track.truth)
        stage, reason = outcome.stage, outcome.reason
        if stage == "done" and (v_learned not in SUCCESSES or v_true not in SUCCESSES):
            stage = "verify"
            r_text = "lost from view" if margin is None else f"r = {margin:.2f} ({v_learned})"
            if unseen is not None:
                r_text = f"not seen ({unseen})"
            d_text = "not resting on the target surface" if d is None else f"d = {d * 100:+.1f} cm ({v_true})"
            reason = f"after placing: learned goal {r_text}; true predicate {d_text}"
        results.append(ObjectResult(
            id=track.id, truth=track.truth, stage=stage, reason=reason, attempts=outcome.attempts,
            relays=outcome.relays, verdict_learned=v_learned, verdict_true=v_true, margin=margin,
            signed_distance_m=d, arm=outcome.arm, target=outcome.target, support=outcome.support,
            planning_s=tuple(outcome.planning_s), room_in_true_region=outcome.room, selected=True,
            wanted=None if track.truth is None else track.truth in wanted,
        ))
    for track, name, reason, rejected in missed:
        margin, v_learned, d, v_true = grade(None if track is None else track.belief, name)
        results.append(ObjectResult(
            id="" if track is None else track.id, truth=name, stage="not_selected", reason=reason, attempts=0,
            relays=0, verdict_learned=v_learned, verdict_true=v_true, margin=margin, signed_distance_m=d,
            selected=False, wanted=True, rejected_by=rejected,
        ))
    # The others: every object the robot did not set out to move (those it moved out of
    # the way are reported as such).
    handled = {t.truth for t in tracks if t.moved and t.truth is not None}
    end_poses = world.object_poses(run.context, include_hidden=True)
    disturbed = []
    for name, p0 in start_poses.items():
        if name in handled:
            continue
        moved = float(np.linalg.norm(end_poses[name].translation() - p0))
        if moved > params.disturbed_distance:
            disturbed.append(Disturbance(name, moved))
    return results, disturbed, len(start_poses) - len(handled)


def true_room(world: World, context: Context, name: str, task: Any, *, clearance: float = 0.005) -> bool:
    """Ground truth, for grading a "place" failure: whether the true target region had a
    spot for the object at all, given where everything truly is (its true size, the other
    objects' true footprints, `clearance` from them, the support's edge and the shelf's
    base). False means the scene was full, whatever the placement strategy.

    The spots tried: a 1 cm grid over the region, six yaws each (`layout.room_in_region`).
    """
    return room_in_region(world.scenario, world.shelf_pose(context), world.object_truths(context), name, task,
                          clearance=clearance)
