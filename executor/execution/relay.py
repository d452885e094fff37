"""Relays (a strategy when no arm reaches both the object and the goal's region): a spot
near the robot's mid-plane where one arm sets the object down and the other takes it on."""

import dataclasses

import numpy as np
import numpy.typing as npt

from executor.execution.grasp import ArmOption, grasp_option, hand_of
from executor.execution.params import ExecutionFailure
from executor.execution.place import (
    choose_place,
    goal_candidates,
    place_among,
    target_support,
)
from executor.execution.state import Execution
from executor.motion.grasping import ObjectEstimate, grasp_candidates
from executor.motion.placement import (
    Placement,
    PlacementCandidate,
    choose_placement,
    satisfies_placement,
)
from executor.motion.placement_rules import support_grid
from executor.motion.planning import PlanningError
from executor.world.footprints import Footprint, Support
from executor.world.tasks import ShelfPose

FloatArray = npt.NDArray[np.float64]


# Relay spots lie within this distance (m) of the robot's mid-plane (y_W = 0), where both
# arms reach; objects moved out of the way go there last.
RELAY_BAND = 0.2


class _StopSearch(Exception):
    """Ends a relay search that has checked enough spots (internal)."""


def choose_relay(
    run: Execution,
    estimate: ObjectEstimate,
    options: list[ArmOption],
    others: list[ObjectEstimate],
    shelf: ShelfPose,
    q_start: FloatArray,
) -> tuple[Placement, ArmOption, float]:
    """A spot near the robot's mid-plane where an arm that grasps the object can put it
    down, and from which the other arm can grasp it and reach a free placement of the
    goal (one arm alone cannot carry it there)."""
    pp = run.params.placement
    goal_support = target_support(run, shelf)
    try:
        around = [o.footprint() for o in others] + run.rules.fixture_obstacles(goal_support, shelf)
        choose_placement(
            goal_candidates(run, shelf), estimate.footprint(), [goal_support], around,
            turns=run.rules.turns(estimate, goal_support, others),
            **run.rules.fit(hand_of(run, options), around, goal_support, shelf),
        )
    except PlanningError:
        # The caller's reason already counts the candidates; say only what it means here.
        raise ExecutionFailure("place", f"no relay helps: the goal's region on the {goal_support.name} has no "
                               "free spot for the object, whichever arm carries it") from None
    grasping = {o.arm for o in options}
    receivers = [a for a in run.world.arms if a not in grasping]
    obstacles = tuple(o.obstacle() for o in others)
    errors = []
    onward_checks = [0]
    for support in run.rules.supports(shelf).values():
        # A grid over the support, nearest the mid-plane first, then nearest the shoulders.
        grid = support_grid(support, pp.relay_grid)
        grid = grid[np.abs(grid[:, 1]) < RELAY_BAND]
        # Not where hE already holds (on another surface, say): set down there, the
        # object would count as done and not be taken on.
        grid = grid[~satisfies_placement(run.goal.expectations, grid, (shelf.x, shelf.y, shelf.yaw))]
        order = np.lexsort((grid[:, 0], np.round(np.abs(grid[:, 1]), 2)))
        candidates = [PlacementCandidate(grid[k].copy(), 0.0, 0.0) for k in order]

        def onward(placed: Footprint, sup: Support) -> bool:
            # From the relay spot, the other arm must reach a grasp and a goal placement
            # (with the footprint grown by `relay_margin`, when it is set).
            grow = 2 * pp.relay_margin
            moved = dataclasses.replace(estimate, p_W=(placed.x, placed.y), yaw=placed.yaw, support=sup.name,
                                        support_z=sup.z, length=estimate.length + grow,
                                        width=estimate.width + grow)
            for arm in receivers:
                unreached: set[tuple[float, float, float]] = set()
                for index, grasp in enumerate(grasp_candidates(moved, run.params.grasp)[:3]):
                    option, _ = grasp_option(run, arm, index, grasp, moved, shelf, run.q_home, obstacles,
                                             unreached=unreached)
                    if option is None:
                        continue
                    # Only a few spots get the (costly) onward check: the goal's region is
                    # the same from every relay spot.
                    onward_checks[0] += 1
                    if onward_checks[0] > pp.relay_onward_checks:
                        raise _StopSearch()
                    try:
                        choose_place(run, moved, [option], others, shelf, run.q_home, leave_room=False)
                    except ExecutionFailure:
                        break
                    return True
            return False

        try:
            return place_among(run, estimate, options, others, shelf, q_start, candidates, support, also=onward)
        except ExecutionFailure as err:
            errors.append(err.reason)
        except _StopSearch:
            errors.append(f"from the first {pp.relay_onward_checks} relay spots the other arm reaches no free "
                          "goal placement")
            break
    raise ExecutionFailure(
        "place", "no arm reaches both the object and the goal's region, and no relay spot is free from which "
        "the other arm reaches the goal: " + "; ".join(errors))
