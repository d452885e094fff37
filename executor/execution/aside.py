"""Where a bystander moved out of the way goes: out of hE's region and away from the
selected objects, or along the goal's support to a spot that leaves the work its room."""

import dataclasses
import itertools
import math
from collections.abc import Callable

import numpy as np
import numpy.typing as npt

from executor.execution.grasp import ArmOption
from executor.execution.params import ExecutionFailure
from executor.execution.place import goal_candidates, place_among, target_support
from executor.execution.relay import RELAY_BAND
from executor.execution.room import fit_in_turn
from executor.execution.state import Execution
from executor.motion.grasping import ObjectEstimate
from executor.motion.placement import Placement, PlacementCandidate, satisfies_placement
from executor.motion.placement_rules import support_grid
from executor.world.footprints import Footprint, Support
from executor.world.tasks import ShelfPose

FloatArray = npt.NDArray[np.float64]


@dataclasses.dataclass(frozen=True)
class Aside:
    """A bystander's move out of the way (internal): the selected objects whose way it
    keeps out of, a check that its new spot leaves the object it blocked what it lacked,
    and the selected objects still to place (the blocked one first), which a spot on the
    goal's own support must leave room for."""

    work_ids: tuple[str, ...]
    keeps: Callable[[Footprint, Support], bool] | None = None
    to_place: tuple[str, ...] = ()


def choose_aside(
    run: Execution,
    estimate: ObjectEstimate,
    options: list[ArmOption],
    others: list[ObjectEstimate],
    shelf: ShelfPose,
    q_start: FloatArray,
    aside: Aside,
) -> tuple[Placement, ArmOption, float]:
    """A spot out of the way for a bystander (an object the goal does not select),
    nearest where it lies first: its footprint, turned any way, outside hE's region; its
    fingers' room away from the selected objects of `aside.work_ids`, so that it blocks
    neither their placement nor their grasp; and where `aside.keeps` holds. Spots off the
    relay band (near the mid-plane, where one arm hands an object to the other) come
    first, and on each a support other than the goal's first: the goal's support keeps
    its room for the work. A bystander that lies on the goal's support may also be moved
    along it, inside hE's region, to a spot that leaves room there for every object of
    `aside.to_place` (put down in thought, as `place.room_for_work` does): as a person pushes a book to
    the shelf's edge to make room on it."""
    pp = run.params.placement
    shelf_pose = (shelf.x, shelf.y, shelf.yaw)
    supports = run.rules.supports(shelf)
    reach = 0.5 * math.hypot(estimate.length, estimate.width)
    ring = np.array([[math.cos(a), math.sin(a)] for a in np.linspace(0.0, 2 * math.pi, 12, endpoint=False)])
    work = [o for o in others if o.belief_id in set(aside.work_ids)]
    errors = []
    goal_support = target_support(run, shelf).name
    for in_band, name in itertools.product((False, True), sorted(supports, key=lambda n: n == goal_support)):
        support = supports[name]
        grid = support_grid(support, pp.relay_grid)
        # Out of hE's region: the centre, and on the goal's own support (where the
        # footprint would take the work's room) a ring at the footprint's half-diagonal.
        # On another support the region is not at stake: the table beside the shelf
        # keeps the shelf top's room, though hE, over (x, y) only, reaches over it.
        clear = (np.abs(grid[:, 1]) < RELAY_BAND) == in_band
        along = name == goal_support and estimate.support == name and bool(aside.to_place)
        if not along:
            clear &= ~satisfies_placement(run.goal.expectations, grid, shelf_pose)
        if name == goal_support and not along:
            for offset in (reach + pp.aside_margin) * ring:
                clear &= ~satisfies_placement(run.goal.expectations, grid + offset, shelf_pose)
        for o in work:
            room = reach + 0.5 * math.hypot(o.length, o.width) + pp.aside_margin
            clear &= np.hypot(*(grid - np.asarray(o.p_W)).T) > room
        grid = grid[clear]
        if not len(grid):
            continue
        order = np.argsort(np.hypot(*(grid - np.asarray(estimate.p_W)).T), kind="stable")
        candidates = [PlacementCandidate(grid[k].copy(), 0.0, 0.0) for k in order]
        also = aside.keeps
        if along:
            also = leaves_room(run, estimate, others, aside, shelf)
        try:
            # The spots nearest may lie beyond the arm that holds it: more are checked.
            return place_among(run, estimate, options, others, shelf, q_start, candidates, support,
                                    also=also, max_unreachable=3 * pp.max_reach_checks)
        except ExecutionFailure as err:
            band = "near" if in_band else "off"
            errors.append(err.reason.replace("inside the goal's region", "out of the way") + f" ({band} the mid-plane)")
    raise ExecutionFailure("place", "no spot out of the goal's way is free and reachable for it: "
                           + "; ".join(errors))


def leaves_room(run: Execution, estimate: ObjectEstimate, others: list[ObjectEstimate], aside: Aside,
                shelf: ShelfPose) -> Callable[[Footprint, Support], bool]:
    """A check of a spot for a bystander moved along the goal's support: with it there,
    every object of `aside.to_place` still fits the goal's region, put down in thought
    one after another (`executor.execution.room.fit_in_turn`); and `aside.keeps`, if any."""
    estimates = {o.belief_id: o for o in others}
    ids = [i for i in aside.to_place if i in estimates]
    candidates = goal_candidates(run, shelf)

    def check(placed: Footprint, support: Support) -> bool:
        if aside.keeps is not None and not aside.keeps(placed, support):
            return False
        moved = dataclasses.replace(estimate, p_W=(placed.x, placed.y), yaw=placed.yaw)
        return fit_in_turn(run.rules, ids, {**estimates, estimate.belief_id: moved}, candidates, support,
                           shelf) == len(ids)

    return check
