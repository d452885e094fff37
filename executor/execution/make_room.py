"""Making room (a strategy when a selected object finds no free spot or no grasp): move
the bystander without which it would have one out of its way."""

import dataclasses
import math
import time
from collections.abc import Callable, Sequence

import numpy as np
import numpy.typing as npt

from executor.execution.aside import Aside
from executor.execution.grasp import Carrier, arm_options, carriers_of, reaches_place
from executor.execution.params import ExecutionFailure
from executor.execution.perceive import object_estimates, perceive, shelf_of
from executor.execution.place import goal_candidates, target_support
from executor.execution.plan import plan_pick_place
from executor.execution.results import MovedAside
from executor.execution.simulate import hand_way, run_plan
from executor.execution.state import Execution
from executor.execution.tracks import Track, match_tracks
from executor.motion.grasping import ObjectEstimate, grasp_candidates
from executor.motion.placement import Placement, choose_placement
from executor.motion.planning import PlanningError
from executor.world.footprints import Footprint, Support
from executor.world.tasks import ShelfPose

FloatArray = npt.NDArray[np.float64]


def make_room(run: Execution, track: Track, tracks: list[Track], work: Sequence[Track],
              failure: ExecutionFailure, *, tried: Sequence[str] = ()) -> MovedAside | None:
    """Move one bystander (an object the goal does not select) out of the way of a
    selected object that found no free spot in the goal's region ("place") or no grasp
    its fingers get down to ("ik"): the first, by `blockers`, without which the object
    would have that spot or grasp, and which an arm can put out of the way
    (`choose_aside`). None when no bystander helps or none can be moved; else what was
    moved, or how moving it failed. Bystanders of `tried` (belief ids) are not moved again."""
    state = perceive(run)
    match_tracks(tracks, state)
    if track.belief is None:
        return None
    shelf = shelf_of(run, state)
    estimates = object_estimates(run, state, shelf)
    target = estimates.get(track.belief.id)
    if target is None:
        return None
    work_ids = sorted(t.belief.id for t in work if t.belief is not None)
    by_id = {t.belief.id: t for t in tracks if t.belief is not None}
    bystanders = [estimates[i] for i in estimates if i in by_id and i not in work_ids and by_id[i].id not in tried
                  and not by_id[i].belief.merged and not run.goal.evaluate_criteria(by_id[i].belief).satisfied]
    others = [e for i, e in estimates.items() if i != target.belief_id]
    q_start = run.world.command_source.desired_state(run.context)[: len(run.q_home)]
    reasons = []
    for blocker, freed in blockers(run, target, bystanders, others, failure.stage, shelf, q_start):
        aside = by_id[blocker.belief_id]
        if failure.stage == "ik":
            keeps = keeps_grasp(run, target, blocker, others, shelf, q_start)
        else:
            keeps = keeps_spot(run, freed)
        t_plan = time.perf_counter()
        try:
            to_place = (track.belief.id,) + tuple(t.belief.id for t in run.pending if t.belief is not None)
            plan = plan_pick_place(run, aside, state, allow_relay=False, aside=Aside(tuple(work_ids), keeps, to_place))
        except ExecutionFailure as err:
            reasons.append(f"{blocker.belief_id}: {err.reason}")
            continue
        finally:
            elapsed = time.perf_counter() - t_plan
            run.planning_s += elapsed
        if run.replay is not None:
            run.replay.mark_target(aside.id, plan.target, time=run.context.get_time(), aside=True)
        aside.moved = True
        slipped = run_plan(run, plan)
        if slipped is None:
            aside.expected_xy = np.array(plan.target[:2])
        else:
            aside.carried_xy = hand_way(run, plan, aside.expected_xy)
        return MovedAside(id=aside.id, truth=aside.truth, for_id=track.id, blocked=failure.stage,
                          stage="done" if slipped is None else "grasp", reason=slipped or "",
                          arm=plan.arm, target=plan.target, planning_s=elapsed)
    if reasons:
        run.issues.append(f"no bystander could be moved out of {track.id}'s way: " + "; ".join(reasons))
    return None


def blockers(
    run: Execution,
    target: ObjectEstimate,
    bystanders: Sequence[ObjectEstimate],
    others: list[ObjectEstimate],
    stage: str,
    shelf: ShelfPose,
    q_start: FloatArray,
) -> list[tuple[ObjectEstimate, Placement | None]]:
    """The bystanders without which `target` would have what it lacked, best first, each
    with the spot its removal frees: for "place", a free spot in the goal's region where
    the bystander lies (the first in activation order first); for "ik", a grasp that an
    arm reaches (the nearest first; no spot). At most
    `PlacementParams.aside_candidates` are checked."""
    pp = run.params.placement
    found: list[tuple[float, ObjectEstimate, Placement | None]] = []
    if stage == "place":
        support = target_support(run, shelf)
        candidates = goal_candidates(run, shelf)
        fixtures = run.rules.fixture_obstacles(support, shelf)
        size = 0.5 * math.hypot(target.length, target.width)
        hand = run.rules.presumed_hand(target)
        # The freed spot must be one that an arm reaches with the object in hand: one that
        # takes it where it lies, or another after a relay.
        carriers = carriers_of(run, target, others, shelf)
        grasp = carriers[0].grasp if carriers else grasp_candidates(target, run.params.grasp)[0]
        carriers += [Carrier(arm, grasp, run.q_home) for arm in run.world.arms
                     if arm not in {c.arm for c in carriers}]
        on_support = [b for b in bystanders if b.support == support.name]
        for bystander in on_support:
            reach = size + 0.5 * math.hypot(bystander.length, bystander.width) + pp.clearance
            near = [k for k, c in enumerate(candidates) if math.dist(c.p_W, bystander.p_W) < reach]
            if not near:
                continue
            around = [o for o in others if o is not bystander]
            obstacles = [o.footprint() for o in around] + fixtures
            try:
                spot = choose_placement(
                    [candidates[k] for k in near], target.footprint(), [support], obstacles,
                    reachable=lambda placed, sup: reaches_place(run, carriers, target, placed, sup, around, shelf),
                    max_reach_checks=pp.arrange_reach_checks, turns=run.rules.turns(target, support, others),
                    **run.rules.fit(hand, obstacles, support, shelf))
            except PlanningError:
                continue
            found.append((next(k for k in near if candidates[k] is spot.candidate), bystander, spot))
            if len(found) >= pp.aside_candidates:
                break
    elif stage == "ik":
        grasps = grasp_candidates(target, run.params.grasp)
        around = target.footprint()
        near = sorted((b for b in bystanders if b.support == target.support
                       and around.overlaps(b.footprint(), clearance=2 * pp.aside_margin)),
                      key=lambda b: math.dist(b.p_W, target.p_W))
        for bystander in near[: pp.aside_candidates]:
            obstacles = tuple(o.obstacle() for o in others if o is not bystander)
            try:
                arm_options(run, target, grasps, shelf, q_start, obstacles)
            except ExecutionFailure:
                continue
            found.append((math.dist(bystander.p_W, target.p_W), bystander, None))
    return [(b, spot) for _, b, spot in sorted(found, key=lambda f: f[0])]


def keeps_spot(run: Execution, freed: Placement) -> Callable[[Footprint, Support], bool]:
    """Whether a bystander put down at a spot keeps clear of the spot its removal freed
    for the selected object (with the fingers' room): else it would be put back in the
    way, as near where it lay as it can be."""
    margin = run.params.placement.aside_margin

    def keeps(placed: Footprint, support: Support) -> bool:
        return support.name != freed.support.name or not placed.overlaps(freed.footprint, clearance=margin)

    return keeps


def keeps_grasp(run: Execution, target: ObjectEstimate, blocker: ObjectEstimate, others: list[ObjectEstimate],
                shelf: ShelfPose, q_start: FloatArray) -> Callable[[Footprint, Support], bool]:
    """Whether `blocker`, put down at a spot, leaves `target` a grasp that an arm reaches."""
    grasps = grasp_candidates(target, run.params.grasp)
    around = tuple(o.obstacle() for o in others if o is not blocker)

    def keeps(placed: Footprint, support: Support) -> bool:
        moved = dataclasses.replace(blocker, p_W=(placed.x, placed.y), yaw=placed.yaw, support=support.name,
                                    support_z=support.z)
        try:
            arm_options(run, target, grasps, shelf, q_start, around + (moved.obstacle(),))
        except ExecutionFailure:
            return False
        return True

    return keeps
