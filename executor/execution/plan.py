"""Plan one pick-and-place: grasp and arm, place (or relay, or a spot out of the way), and
the timed motion of the arm, each move planned, timed and densely re-checked."""

import dataclasses

import numpy as np
import numpy.typing as npt
from pydrake.math import RigidTransform

from executor.execution.aside import Aside, choose_aside
from executor.execution.grasp import ArmOption, PlaceSolution, arm_options, spot_key
from executor.execution.params import ExecutionFailure, stage_of
from executor.execution.perceive import shelf_of
from executor.execution.place import choose_place
from executor.execution.relay import choose_relay
from executor.execution.state import Execution
from executor.execution.tracks import Track
from executor.motion.collision import Obstacle, SceneState
from executor.motion.grasping import (
    Grasp,
    GraspError,
    ObjectEstimate,
    estimate_object,
    grasp_candidates,
    place_pose,
)
from executor.motion.moves import Move, TimedMotion, plan_motion
from executor.motion.placement import Placement
from executor.motion.planning import PlanningError
from executor.world.tasks import ShelfPose
from perception.state import WorldState

FloatArray = npt.NDArray[np.float64]


@dataclasses.dataclass(frozen=True, eq=False)
class PickPlacePlan:
    """A planned pick-and-place of one object.

    Attributes:
        arm: the arm.
        estimate: the object as perception saw it.
        grasp: the grasp.
        placement: the chosen placement.
        turn: the yaw (rad) the object is turned by.
        motion: the timed motion of the arm's 9 rows.
        q_start: the robot's positions at the start (18).
        relay: True when the placement is a relay spot on the way, not the goal.
    """

    arm: str
    estimate: ObjectEstimate
    grasp: Grasp
    placement: Placement
    turn: float
    motion: TimedMotion
    q_start: FloatArray
    relay: bool = False

    @property
    def target(self) -> tuple[float, float, float]:
        fp = self.placement.footprint
        return (fp.x, fp.y, self.placement.support.z)


def plan_pick_place(run: Execution, target: Track, state: WorldState, *, allow_relay: bool = True,
                    aside: Aside | None = None) -> PickPlacePlan:
    """Choose grasp, arm and placement and plan the timed motion; when no arm reaches
    both the object and the goal's region, a relay: a place in between from which the
    other arm can take it to the goal. A grasp whose motion cannot be planned gives way
    to the next one. With `aside`, the object is a bystander to be put out of the way
    (`choose_aside`)."""
    shelf = shelf_of(run, state)
    shelf_tuple = (shelf.x, shelf.y, shelf.yaw)
    grasp_params = run.params.grasp
    try:
        estimate = estimate_object(target.belief, run.scenario, shelf_tuple, params=grasp_params)
        grasps = grasp_candidates(estimate, grasp_params)
    except GraspError as err:
        raise ExecutionFailure("grasp", str(err)) from None
    others = [
        estimate_object(b, run.scenario, shelf_tuple, params=grasp_params)
        for b in state.beliefs
        if b.id != target.belief.id
    ]
    obstacles = tuple(o.obstacle() for o in others)
    q_start = run.world.command_source.desired_state(run.context)[: len(run.q_home)]
    run.scene.set_shelf(shelf)
    excluded: set[tuple[str, int]] = set()
    errors: list[str] = []
    stage = "path"
    for _ in range(run.params.grasp_rounds):
        try:
            options = arm_options(run, estimate, grasps, shelf, q_start, obstacles, excluded)
        except ExecutionFailure:
            if errors:
                break
            raise
        relay = False
        # Only one arm reaches the object: the other may reach the goal's region, so
        # give up on the first sooner.
        relay_possible = allow_relay and aside is None and {o.arm for o in options} != set(run.world.arms)
        try:
            if aside is not None:
                placement, option, turn = choose_aside(run, estimate, options, others, shelf, q_start, aside)
            else:
                placement, option, turn = choose_place(run, 
                    estimate, options, others, shelf, q_start,
                    max_unreachable=run.params.placement.reach_checks_before_relay if relay_possible else None,
                )
        except ExecutionFailure as err:
            if not relay_possible:
                raise
            try:
                placement, option, turn = choose_relay(run, estimate, options, others, shelf, q_start)
            except ExecutionFailure as relay_err:
                raise ExecutionFailure("place", f"{err.reason}; {relay_err.reason}") from None
            relay = True
        # The arm with the shorter motion first; the other arm when its path fails.
        key = spot_key(placement.footprint)
        for opt in [option] + [o for o in options if o is not option and key in o.place]:
            run.plan_counter += 1
            try:
                moves = pick_place_moves(run, opt, opt.place[key], estimate, placement, obstacles, q_start, shelf)
                motion = plan_motion(run.scene, opt.arm, q_start, moves, shelf=shelf,
                                     seed=run.seed * 1000 + run.plan_counter)
            except PlanningError as err:
                errors.append(f"{opt.arm} arm: {err}")
                stage = stage_of(err)
                excluded.add((opt.arm, opt.index))
                continue
            return PickPlacePlan(opt.arm, estimate, opt.grasp, placement, turn, motion, q_start, relay)
    raise ExecutionFailure(stage, "; ".join(errors))


def pick_place_moves(
    run: Execution,
    option: ArmOption,
    solution: PlaceSolution,
    estimate: ObjectEstimate,
    placement: Placement,
    obstacles: tuple[Obstacle, ...],
    q_start: FloatArray,
    shelf: ShelfPose,
) -> list[Move]:
    """The pick-and-place as moves of the arm's 9 rows."""
    mp, gp = run.params.motion, run.params.grasp
    arm, grasp = option.arm, option.grasp
    rows = run.scene.arm_rows(arm)

    def row(q: FloatArray, opening: float) -> FloatArray:
        out = q[rows].copy()
        out[7:] = 0.5 * opening
        return out

    held = grasp.held(shrink=run.params.held_shrink)
    free = SceneState(obstacles)
    carrying = SceneState(obstacles, held)
    placed = Obstacle("placed", (placement.footprint.x, placement.footprint.y,
                                 placement.support.z + 0.5 * estimate.height),
                      (placement.footprint.length, placement.footprint.width, estimate.height),
                      placement.footprint.yaw)
    release = run.rules.release_opening(grasp)
    home_opening = float(run.q_home[rows[7:]].sum())
    turn = placement.footprint.yaw - estimate.yaw
    X_place = place_pose(grasp, [placement.footprint.x, placement.footprint.y], placement.support.z, turn, gp)
    X_preplace = RigidTransform(X_place.rotation(), X_place.translation() + [0.0, 0.0, gp.approach_height])
    with_target = SceneState(obstacles + (estimate.obstacle(),))
    ready = run.scene.ready.get(arm)

    def via_ready(opening: float) -> tuple[FloatArray, ...]:
        if ready is None:
            return ()
        out = ready.copy()
        out[7:] = 0.5 * opening
        return (out,)

    # Transit over the top: rise to the higher of the two ends, cross, then descend.
    X_lift = grasp.lifted(gp)
    z_carry = max(X_lift.translation()[2], X_preplace.translation()[2])
    carry_via = []
    for q_seed, X in ((option.q_lift, X_lift), (solution.q_preplace, X_preplace)):
        if X.translation()[2] < z_carry - 0.01:
            X_high = RigidTransform(X.rotation(), [*X.translation()[:2], z_carry])
            high = run.scene.solve_ik(arm, X_high, shelf=shelf, q_seed=q_seed, opening=grasp.across,
                                       state=carrying, restarts=0)
            if high.success:
                carry_via.append(row(high.q, grasp.closed))
    return [
        Move("open", row(q_start, grasp.opening), with_target, mp.finger_speed),
        Move("approach", row(option.q_pregrasp, grasp.opening), with_target, mp.transit_speed, plan=True,
             via=via_ready(grasp.opening)),
        Move("descend", row(option.q_grasp, grasp.opening), free, mp.contact_speed, via=option.descend),
        Move("close", row(option.q_grasp, grasp.closed), free, mp.finger_speed, dwell=0.3, check=False),
        Move("lift", row(option.q_lift, grasp.closed), carrying, mp.contact_speed, via=option.lift,
             check_opening=grasp.across),
        Move("transit", row(solution.q_preplace, grasp.closed), carrying, mp.transit_speed, plan=True,
             via=tuple(carry_via), check_opening=grasp.across),
        Move("lower", row(solution.q_place, grasp.closed), carrying, mp.contact_speed, via=solution.lower,
             check_opening=grasp.across),
        Move("release", row(solution.q_place, release), free, mp.finger_speed, dwell=0.3, check=False),
        Move("retreat", row(solution.q_retreat, release), free, mp.contact_speed, via=solution.retreat),
        Move("return", row(run.q_home, release), SceneState(obstacles + (placed,)), mp.transit_speed, plan=True,
             via=via_ready(release)),
        Move("rest", row(run.q_home, home_opening), SceneState(obstacles + (placed,)), mp.finger_speed),
    ]
