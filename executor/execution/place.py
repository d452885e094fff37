"""Choose a place: hE's candidates, prototype first, then by decreasing activation, on
the support hE expects; the first free one an arm reaches (those that leave room for the
objects still to do first), with the arm of the shortest motion. And how many of the work
the goal's region and the true region have room for (`room_for_work`)."""

from collections.abc import Callable, Sequence

import numpy as np
import numpy.typing as npt

from executor.execution.arrange import arrange
from executor.execution.grasp import ArmOption, hand_of, place_solution, spot_key
from executor.execution.params import ExecutionFailure
from executor.execution.perceive import object_estimates, shelf_of
from executor.execution.room import Room, fit_in_turn, true_region_candidates
from executor.execution.state import Execution
from executor.execution.tracks import Track
from executor.motion.grasping import ObjectEstimate
from executor.motion.moves import joint_distance
from executor.motion.placement import (
    Fitting,
    Placement,
    PlacementCandidate,
    choose_placement,
    leave_room_first,
    location_terms,
    placement_candidates,
)
from executor.motion.planning import PlanningError
from executor.world.footprints import Footprint, Support, from_frame
from executor.world.tasks import ShelfPose, true_region
from learning.goal import GoalTerm
from perception.state import WorldState

FloatArray = npt.NDArray[np.float64]


def goal_candidates(run: Execution, shelf: ShelfPose) -> list[PlacementCandidate]:
    """hE's placement candidates, prototype first, within the margin limit."""
    pp = run.params.placement
    key = (shelf.x, shelf.y, shelf.yaw)
    if key not in run.goal_candidates:
        try:
            # The same samples at every call of this execution, so that a relay's check of
            # the onward placement sees the candidates the onward plan will (and they are
            # drawn once for each shelf pose seen).
            candidates = placement_candidates(run.goal.expectations, key, rng=np.random.default_rng(run.seed),
                                              samples_per_model=pp.samples_per_model)
        except PlanningError as err:
            raise ExecutionFailure("place", err.reason) from None
        # Candidates well inside the learned region first (both in activation order): the
        # object lands a few millimetres off its target, and should still be clearly in.
        inside = [c for c in candidates if c.margin <= pp.preferred_margin]
        run.goal_candidates[key] = inside + [c for c in candidates if pp.preferred_margin < c.margin <= pp.max_margin]
    return list(run.goal_candidates[key])


def target_support(run: Execution, shelf: ShelfPose) -> Support:
    """The support hE expects: the shelf top when the prototype of hE's location models
    lies on the perceived shelf, else the table."""
    supports = run.rules.supports(shelf)
    prototype = _location_prototype(run.goal.expectations, shelf)
    if prototype is None:
        raise ExecutionFailure("place", "the goal expects no location (hE has no location or shelf_location model)")
    return supports["shelf"] if supports["shelf"].top.contains_points(prototype[None])[0] else supports["table"]


def choose_place(
    run: Execution,
    estimate: ObjectEstimate,
    options: list[ArmOption],
    others: list[ObjectEstimate],
    shelf: ShelfPose,
    q_start: FloatArray,
    *,
    max_unreachable: int | None = None,
    leave_room: bool = True,
) -> tuple[Placement, ArmOption, float]:
    """The placement (prototype first, then by activation; with `leave_room`, those
    that leave the objects still to do a free spot first) and the arm that reaches it
    with the shortest motion; give up after `max_unreachable` unreachable candidates
    (default `PlacementParams.max_reach_checks`)."""
    candidates = goal_candidates(run, shelf)
    support = target_support(run, shelf)
    first = None
    if leave_room:
        first = arrange(run, estimate, options, others, shelf, candidates, support)
        candidates = order_for_room(run, estimate, hand_of(run, options), candidates, support, others, shelf)
    return place_among(run, estimate, options, others, shelf, q_start, candidates, support,
                            max_unreachable=max_unreachable, first=first)


def order_for_room(
    run: Execution,
    estimate: ObjectEstimate,
    hand: tuple[float, float, float, float, float] | None,
    candidates: list[PlacementCandidate],
    support: Support,
    others: list[ObjectEstimate],
    shelf: ShelfPose,
) -> list[PlacementCandidate]:
    """`candidates` reordered so that those after which every object still to do has a
    free spot in the goal's region come first (each in activation order).

    See `leave_room_first`; the objects still to do are those of `pending`, each with
    its first grasp's fingers.
    """
    pp = run.params.placement
    pending = {t.belief.id for t in run.pending if t.belief is not None}
    later = [o for o in others if o.belief_id in pending]
    if not later or pp.room_checks <= 0:
        return candidates
    fixtures = run.rules.fixture_obstacles(support, shelf)
    return leave_room_first(
        candidates,
        Fitting(estimate.footprint(), run.rules.turns(estimate, support, others), hand),
        [Fitting(o.footprint(), run.rules.turns(o, support, others), run.rules.presumed_hand(o)) for o in later],
        support,
        [o.footprint() for o in others] + fixtures,
        [o.footprint() for o in others if o.belief_id not in pending] + fixtures,
        clearance=pp.clearance, hand_clearance=pp.hand_clearance, edge_margin=pp.edge_margin,
        room_margin=pp.room_margin, checks=pp.room_checks, flat=run.rules.flat_fixtures(support, shelf),
    )


def place_among(
    run: Execution,
    estimate: ObjectEstimate,
    options: list[ArmOption],
    others: list[ObjectEstimate],
    shelf: ShelfPose,
    q_start: FloatArray,
    candidates: list[PlacementCandidate],
    support: Support,
    *,
    also: Callable[[Footprint, Support], bool] | None = None,
    max_unreachable: int | None = None,
    first: Placement | None = None,
) -> tuple[Placement, ArmOption, float]:
    """The first candidate on `support` that is free and that an arm option reaches (and
    that passes `also`), with the arm of the shortest motion; `first` (a spot and turn
    from `arrange`) before all of them."""
    pp = run.params.placement
    obstacles = [o.footprint() for o in others] + run.rules.fixture_obstacles(support, shelf)
    reached: dict[tuple[float, float, float], ArmOption] = {}

    # Arms that cannot reach a spot at all (not merely collide there): other turns of the
    # object at the same spot are not tried with them.
    beyond: dict[tuple[float, float], set[str]] = {}

    def reachable(placed: Footprint, sup: Support) -> bool:
        turn = placed.yaw - estimate.yaw
        spot = (round(placed.x, 6), round(placed.y, 6))
        unreachable = beyond.setdefault(spot, set())
        best = None
        # The arm whose shoulder is nearest first; another arm only when that one fails,
        # or when it is about as near (then the shorter motion decides).
        by_reach = sorted(options, key=lambda o: float(np.hypot(placed.x - run.shoulders[o.arm][0],
                                                                placed.y - run.shoulders[o.arm][1])))
        nearest = None
        for option in by_reach:
            reach = float(np.hypot(placed.x - run.shoulders[option.arm][0], placed.y - run.shoulders[option.arm][1]))
            if best is not None and reach > nearest + pp.similar_reach:
                break
            if option.arm in unreachable:
                continue
            solution = place_solution(run, option, placed, sup, turn, others, shelf)
            if isinstance(solution, str):
                if solution == "out of reach":
                    unreachable.add(option.arm)
                continue
            if nearest is None:
                nearest = reach
            option.place[spot_key(placed)] = solution
            rows = run.scene.arm_rows(option.arm)[:7]
            length = (joint_distance(q_start[rows], option.q_pregrasp[rows])
                      + joint_distance(option.q_lift[rows], solution.q_preplace[rows])
                      + joint_distance(solution.q_retreat[rows], run.q_home[rows]))
            if best is None or length < best[0]:
                best = (length, option)
        if best is None or (also is not None and not also(placed, sup)):
            return False
        reached[spot_key(placed)] = best[1]
        return True

    geometry = run.rules.fit(hand_of(run, options), obstacles, support, shelf)
    placement = None
    if first is not None:
        try:
            placement = choose_placement([first.candidate], estimate.footprint(), [support], obstacles,
                                         reachable=reachable, max_reach_checks=1,
                                         turns=[first.footprint.yaw - estimate.yaw], **geometry)
        except PlanningError:
            placement = None  # planned fully, the arranged spot fails: the usual order
    if placement is None:
        try:
            placement = choose_placement(
                candidates, estimate.footprint(), [support], obstacles, reachable=reachable,
                max_reach_checks=pp.max_reach_checks if max_unreachable is None else max_unreachable,
                turns=run.rules.turns(estimate, support, others), **geometry,
            )
        except PlanningError as err:
            raise ExecutionFailure("place", f"{err.reason} on the {support.name}") from None
    option = reached[spot_key(placement.footprint)]
    return placement, option, placement.footprint.yaw - estimate.yaw


def room_for_work(run: Execution, work: Sequence[Track], state: WorldState) -> Room | None:
    """How many of the work fit, put down in thought in hE's region and in the true
    region (`executor.execution.room`); None when the shelf was not seen."""
    try:
        shelf = shelf_of(run, state)
    except ExecutionFailure:
        return None
    estimates = object_estimates(run, state, shelf)
    ids = [t.belief.id for t in work if t.belief.id in estimates]
    try:
        learned = fit_in_turn(run.rules, ids, estimates, goal_candidates(run, shelf), target_support(run, shelf),
                              shelf)
    except ExecutionFailure:
        learned = 0  # hE has no location: no room anywhere
    # The true region is the simulator's, around the shelf where it truly stands.
    area = true_region(run.task_spec, run.scenario, run.world.shelf_pose(run.context))
    support = run.rules.supports(shelf)["shelf" if run.task_spec.target == "shelf_top" else "table"]
    spots = true_region_candidates(area, depth=run.params.thresholds.clearly_distance)
    return Room(objects=len(work), learned_region=learned,
                true_region=fit_in_turn(run.rules, ids, estimates, spots, support, shelf))


def _location_prototype(expectations: Sequence[GoalTerm], shelf: ShelfPose) -> FloatArray | None:
    """Where hE's location models put their prototype in W (the shelf-frame model first)."""
    terms = location_terms(expectations)
    for percept in ("shelf_location", "location"):
        for term in terms:
            if term.percept == percept:
                mean = term.model.mean_
                if percept == "shelf_location":
                    return from_frame((shelf.x, shelf.y, shelf.yaw), mean[None])[0]
                return np.asarray(mean, dtype=np.float64)
    return None
