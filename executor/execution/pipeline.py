"""Carrying out a learned goal: the executor's stages, one module each, in a pipeline.

`execute_task(world, context, goal, task, seed=...)` runs the design card's
planning-integrated executor on the scene in `context`, passing one `state.Execution`
from stage to stage:

1. Perceive (`perceive`): the camera's frame, a lost one captured again, up to
   `capture_attempts` times, before the perception fails (the object's stage "perceive",
   or "verify" at the end).
2. Select (`select`): the beliefs that satisfy hC and do not yet satisfy hE are the work;
   order it (`order`), nearest to a shoulder first.
3. Choose a place (`place`): candidates at the prototype of hE's location models, then
   outward by decreasing activation (executor.motion.placement), rejecting footprints that
   collide, overhang their support or cannot be reached (IK with the grasp's hand-object
   pose); arranged for the arms that carry the objects still to do (`arrange`).
4. Choose a grasp and an arm (`grasp`): grasps from the belief (executor.motion.grasping);
   key poses by IK, either arm, chosen by reachability and then motion length.
5. Plan the motion (`plan`): open, approach, descend, close, lift, transit, lower, open,
   retreat, return, each planned, timed and densely re-checked (executor.motion.moves).
6. Run it in simulation (`simulate`) with contact physics (friction grasp). The fingers'
   opening tells a dropped or missed object (they close past its width); the arm then
   backs off, the scene is perceived again and a new grasp is tried, up to `max_attempts`.
7. Verify (`verify`) after the objects settle: re-perceive, grade each object against the
   learned goal (margin r) and the task's true predicate (signed distance d), and list the
   other objects that moved more than `disturbed_distance`.

Two strategies step in when a stage fails. When no arm reaches both the object and the
goal's region, a relay (`relay`): the object is set down where the other arm takes it on.
When an object finds no free spot in the goal's region, or no grasp its fingers get down
to, because of objects the goal does not select, up to `make_room` of them are moved out of
its way first (`make_room`, their spots from `aside`), each reported under `moved_aside`.
After the first pass over the work, the objects that found no spot or grasp are tried again
while others have moved since.

The robot's decisions use perception only. The simulator's ground truth is read for
grading alone: the true verdicts, which objects were disturbed, and the names in the
report. Every object not done says the stage that failed and why.
"""

import time
from collections.abc import Sequence
from typing import Any

import numpy as np
from pydrake.systems.framework import Context

from executor.execution.make_room import make_room
from executor.execution.order import RETRY_PASSES, nearest_first, retry_queue
from executor.execution.params import ExecutionFailure, ExecutionParams
from executor.execution.perceive import perceive, truth_names
from executor.execution.place import room_for_work
from executor.execution.plan import plan_pick_place
from executor.execution.results import (
    ExecutionReport,
    ExecutionTiming,
    MovedAside,
    ObjectResult,
)
from executor.execution.select import missed_work, select_work, true_work
from executor.execution.simulate import Abort, hand_way, run_plan, settle
from executor.execution.state import Execution, Outcome, open_execution
from executor.execution.tracks import Track, match_tracks, track_of
from executor.execution.verdicts import FAILED
from executor.execution.verify import true_room, verify
from executor.motion.goal_reach import check_goal_reachable
from executor.motion.scene import PlanningScene
from executor.world.diagram import World
from learning.goal import TaskGoal
from perception.state import WorldState


def execute_task(
    world: World,
    context: Context,
    goal: TaskGoal,
    task: str,
    *,
    seed: int,
    params: ExecutionParams = ExecutionParams(),
    scene: PlanningScene | None = None,
    replay: Any = None,
) -> ExecutionReport:
    """Carry out a learned goal in the scene held by `context`.

    Args:
        world: the simulated world.
        context: a root context with the scene laid out (e.g. `World.apply_layout`); it is
            simulated forward in place.
        goal: the learned goal (hC, hE).
        task: the task's name in the scenario, for the true predicate (grading).
        seed: seeds every random choice (placement sampling, IK restarts, OMPL).
        params: execution parameters.
        scene: a planning scene of the world to reuse (built when None, ~0.5 s).
        replay: an `executor.execution.replay.ReplayRecorder` on the world's Meshcat, or None.

    Returns:
        The report: per selected object its stage, reason, attempts and both verdicts,
        the disturbed objects and the timing. When the camera lost every frame of the
        first perception (the scenario's `faults.dropped_frame_rate`), nothing was selected
        or moved and the report's `failure` says so.

    Raises:
        UnreachableGoalError: hE's location region lies beyond both arms (nothing is run).
    """
    wall0 = time.perf_counter()
    if scene is None:
        scene = PlanningScene(world.scenario, params=params.motion, seed=seed)
    else:
        scene.seed = seed
    check_goal_reachable(goal, scene)
    run = open_execution(world, context, goal, task, seed=seed, params=params, scene=scene, replay=replay)
    settle(run)
    try:
        state = perceive(run)
    except ExecutionFailure as err:
        # Nothing seen, nothing selected or moved: a report that says so (not a success).
        timing = ExecutionTiming(run.planning_s, run.simulated_s, run.simulation_wall_s, time.perf_counter() - wall0)
        # The true work is still the task's: none of it was done.
        unseen = tuple(
            ObjectResult(id="", truth=name, stage="not_selected", reason=f"the scene was not seen ({err.reason})",
                         attempts=0, relays=0, verdict_learned=FAILED, verdict_true=FAILED, margin=None,
                         signed_distance_m=None, selected=False, wanted=True)
            for name in sorted(true_work(world, context, run.task_spec))
        )
        return ExecutionReport(
            task=task, seed=seed, time_step=float(world.plant.time_step()), objects=unseen, skipped=(), disturbed=(),
            bystanders=len(world.object_poses(context)), issues=tuple(run.issues), timing=timing,
            failure=f"perceive: {err.reason}; nothing was selected or moved",
        )
    truth = truth_names(run, state)
    start_poses = {n: X.translation().copy() for n, X in world.object_poses(context).items()}
    wanted = true_work(world, context, run.task_spec)
    tracks = [track_of(b, truth.get(b.id)) for b in state.beliefs]
    if replay is not None:
        replay.draw_goal(goal, state.landmarks.get("shelf"), world.scenario, run.task_spec, world.shelf_pose(context))
    work, skipped = select_work(goal, tracks)
    work = nearest_first(work, run.shoulders)
    missed = missed_work(goal, wanted, work, tracks, skipped)
    skipped = [s for s in skipped if s.truth not in wanted]
    room = room_for_work(run, work, state)
    outcomes = {track.id: Outcome() for track in work}
    asides: list[MovedAside] = []
    aborted = None
    # A first pass in order; then the objects that found no spot or grasp, while others
    # have moved since they failed (moving them may have made room).
    queue = list(work)
    for attempt_pass in range(1 + RETRY_PASSES):
        first = attempt_pass == 0
        for k, track in enumerate(queue):
            outcome = outcomes[track.id]
            if aborted is not None:
                if first:
                    outcome.fail(*aborted)
                continue
            run.pending = tuple(queue[k + 1:])
            outcome.fail("done", "")
            try:
                _attempt(run, track, tracks, work, state if first and k == 0 else None, outcome, asides)
            except ExecutionFailure as err:
                outcome.fail(err.stage, err.reason)
                outcome.failed_after = run.runs
                if err.stage == "place" and track.truth is not None:
                    outcome.room = true_room(world, context, track.truth, run.task_spec)
            except Abort as err:
                outcome.fail(err.stage, str(err))
                aborted = (err.stage, f"not attempted: {err}")
        queue = retry_queue(work, outcomes, run.runs)
        if not queue or aborted is not None:
            break
    results, disturbed, bystanders = verify(run, work, missed, tracks, outcomes, start_poses, wanted)
    if replay is not None:
        replay.show_verdicts(results, {t.id: t.belief for t in tracks}, world.scenario.table.top_z,
                             time=context.get_time())
    timing = ExecutionTiming(run.planning_s, run.simulated_s, run.simulation_wall_s, time.perf_counter() - wall0)
    return ExecutionReport(
        task=task, seed=seed, time_step=float(world.plant.time_step()), objects=tuple(results),
        skipped=tuple(skipped), disturbed=tuple(disturbed), bystanders=bystanders, issues=tuple(run.issues),
        timing=timing, room=room, moved_aside=tuple(asides),
    )


def _attempt(
    run: Execution,
    track: Track,
    tracks: list[Track],
    work: Sequence[Track],
    state: WorldState | None,
    outcome: Outcome,
    asides: list[MovedAside],
) -> None:
    """Pick and place one object (`_handle`); when bystanders keep it from a spot or a
    grasp, move up to `make_room` of them out of its way (recorded in `asides`) and try
    again.

    Raises:
        ExecutionFailure: the stage and reason it could not be done.
    """
    moved: list[str] = []
    # A bystander that slipped from the hand on its way out lies somewhere new: the object is
    # tried again from a new perception, and that bystander may be moved again.
    slipped: list[MovedAside] = []
    while True:
        try:
            _handle(run, track, tracks, state, outcome)
            return
        except ExecutionFailure as err:
            aside = None
            if err.stage in ("place", "ik") and len(moved) + len(slipped) < run.params.make_room:
                aside = make_room(run, track, tracks, work, err, tried=moved)
            if aside is None:
                if not slipped:
                    raise
                notes = "; ".join(f"moving {m.id} out of its way failed: {m.reason}" for m in slipped)
                raise ExecutionFailure(err.stage, f"{err.reason}; {notes}") from None
            asides.append(aside)
            if aside.stage == "done":
                moved.append(aside.id)
            else:
                slipped.append(aside)
        state = None


def _handle(run: Execution, track: Track, tracks: list[Track], state: WorldState | None, outcome: Outcome) -> None:
    """Pick and place one object: relays when one arm cannot carry it all the way, new
    grasps after a slip or drop, until it is placed or `max_attempts` grasps failed.

    Raises:
        ExecutionFailure: the stage and reason it could not be done.
    """
    params = run.params
    failures = 0
    while True:
        if state is None:
            state = perceive(run)
            match_tracks(tracks, state)
        if track.belief is None:
            raise ExecutionFailure("perceive", "perception lost sight of the object")
        if outcome.attempts > 0 and run.goal.evaluate_expectations(track.belief).satisfied:
            return
        t_plan = time.perf_counter()
        try:
            plan = plan_pick_place(run, track, state, allow_relay=outcome.relays < params.max_relays)
        finally:
            elapsed = time.perf_counter() - t_plan
            run.planning_s += elapsed
            outcome.planning_s.append(elapsed)
        outcome.attempts += 1
        outcome.arm, outcome.target, outcome.support = plan.arm, plan.target, plan.placement.support.name
        if run.replay is not None:
            run.replay.mark_target(track.id, plan.target, time=run.context.get_time(), relay=plan.relay)
        track.moved = True
        failure = run_plan(run, plan)
        state = None
        if failure is None:
            track.expected_xy = np.array(plan.target[:2])
            if not plan.relay:
                return
            # Set down on the way: the other arm takes it from here.
            outcome.relays += 1
            continue
        # Slipped or dropped: it lies where it was, where it was going, or on the way.
        track.carried_xy = hand_way(run, plan, track.expected_xy)
        failures += 1
        if failures >= params.max_attempts:
            raise ExecutionFailure("grasp", f"every one of {failures} grasps failed; the last: {failure}")
