"""Choose a grasp and an arm: key poses by IK for the grasp, the lift and the place, and
the straight lines between them; the cheap screens of an arm's reach used when arranging."""

import dataclasses
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt
from pydrake.math import RigidTransform

from executor.execution.params import ExecutionFailure
from executor.execution.state import Execution
from executor.motion.collision import Obstacle, SceneState
from executor.motion.grasping import (
    Grasp,
    GraspError,
    ObjectEstimate,
    grasp_candidates,
    place_pose,
)
from executor.motion.ik import BEYOND_REACH, COLLIDES, UNSOLVED
from executor.motion.moves import first_contact, straight_line_via, strays_into
from executor.motion.planning import PlanningError, first_collision_batch
from executor.world.footprints import Footprint, Support
from executor.world.tasks import ShelfPose

FloatArray = npt.NDArray[np.float64]


@dataclasses.dataclass
class PlaceSolution:
    """One arm's key configurations and straight lines at one placement (internal)."""

    q_place: FloatArray
    q_preplace: FloatArray
    q_retreat: FloatArray
    lower: tuple[FloatArray, ...]
    retreat: tuple[FloatArray, ...]


@dataclasses.dataclass
class ArmOption:
    """An arm with a grasp whose key poses solve and whose straight lines are free (internal)."""

    arm: str
    index: int
    grasp: Grasp
    q_pregrasp: FloatArray
    q_grasp: FloatArray
    q_lift: FloatArray
    descend: tuple[FloatArray, ...]
    lift: tuple[FloatArray, ...]
    place: dict[tuple[float, float, float], PlaceSolution] = dataclasses.field(default_factory=dict)


@dataclasses.dataclass(frozen=True)
class Carrier:
    """An arm that reaches a grasp of an object, for arranging placements (internal): the
    grasp pose by IK only, its configuration the seed for the place pose's."""

    arm: str
    grasp: Grasp
    q_lift: FloatArray


def arm_options(
    run: Execution,
    estimate: ObjectEstimate,
    grasps: list[Grasp],
    shelf: ShelfPose,
    q_start: FloatArray,
    obstacles: tuple[Obstacle, ...],
    excluded: set[tuple[str, int]] = frozenset(),
) -> list[ArmOption]:
    """For each arm (nearest shoulder first), the first grasp (not `excluded`) whose
    pre-grasp, grasp and lift poses solve."""
    arms = sorted(run.world.arms, key=lambda a: float(np.hypot(*(np.asarray(estimate.p_W) - run.shoulders[a]))))
    options, reasons = [], []
    for arm in arms:
        unreached: set[tuple[float, float, float]] = set()
        for index, grasp in enumerate(grasps):
            if (arm, index) in excluded:
                continue
            option, reason = grasp_option(run, arm, index, grasp, estimate, shelf, q_start, obstacles,
                                          unreached=unreached)
            if option is not None:
                options.append(option)
                break
            reasons.append(reason)
    if not options:
        raise ExecutionFailure("ik", "no arm reaches a grasp of the object: " + "; ".join(reasons[:4]))
    return options


def grasp_option(
    run: Execution,
    arm: str,
    index: int,
    grasp: Grasp,
    estimate: ObjectEstimate,
    shelf: ShelfPose,
    q_seed: FloatArray,
    obstacles: tuple[Obstacle, ...],
    *,
    unreached: set[tuple[float, float, float]] | None = None,
) -> tuple[ArmOption | None, str]:
    """The arm's pre-grasp, grasp and lift configurations for a grasp and the straight
    lines between them, or why not.

    `unreached` holds the pre-grasp positions (mm) this arm reaches no configuration of, at
    any of the grasps asked so far; a grasp whose pre-grasp lies there is not solved again.
    Top-down poses at one position differ in yaw alone, which the wrist's roll (more than
    half a turn either way) takes up: the same arm posture reaches all of them or none.
    """
    gp = run.params.grasp
    with_target = SceneState(obstacles + (estimate.obstacle(),))
    without_target = SceneState(obstacles)
    held = SceneState(obstacles, grasp.held(shrink=run.params.held_shrink))
    X_pre = grasp.pregrasp(gp)
    position = tuple(round(float(x), 3) for x in X_pre.translation())
    if unreached is not None and position in unreached:
        return None, f"{arm} pre-grasp: out of reach, as at another grasp of the same position"
    pre = run.scene.solve_ik(arm, X_pre, shelf=shelf, q_seed=q_seed, opening=grasp.opening, state=with_target)
    if not pre.success:
        if unreached is not None and pre.failure in (BEYOND_REACH, UNSOLVED):
            unreached.add(position)
        return None, f"{arm} pre-grasp: {pre.reason}"
    at = run.scene.solve_ik(arm, grasp.X_WG, shelf=shelf, q_seed=pre.q, opening=grasp.opening,
                             state=without_target, restarts=0)
    if not at.success and at.failure == UNSOLVED:
        # At the edge of the arm's reach, the posture found for the pre-grasp may have no
        # way down: search the grasp pose on its own, then the pre-grasp from it.
        at = run.scene.solve_ik(arm, grasp.X_WG, shelf=shelf, q_seed=q_seed, opening=grasp.opening,
                                 state=without_target)
        if at.success:
            pre = run.scene.solve_ik(arm, X_pre, shelf=shelf, q_seed=at.q, opening=grasp.opening,
                                      state=with_target, restarts=0)
            if not pre.success:
                return None, f"{arm} pre-grasp above the grasp: {pre.reason}"
    if not at.success:
        return None, f"{arm} grasp: {at.reason}"
    # Each scene (without the target, then holding it) once: changing the checker's shapes
    # costs milliseconds.
    descend = line(run, arm, pre.q, at.q, X_pre, grasp.X_WG, grasp.opening, without_target, shelf,
                   target=estimate.obstacle())
    if isinstance(descend, str):
        return None, f"{arm} descend: the straight line down to the grasp collides ({descend})"
    lift = run.scene.solve_ik(arm, grasp.lifted(gp), shelf=shelf, q_seed=at.q,
                               opening=grasp.across, state=held, restarts=0)
    if not lift.success:
        return None, f"{arm} lift: {lift.reason}"
    up = line(run, arm, at.q, lift.q, grasp.X_WG, grasp.lifted(gp), grasp.across, held, shelf,
                   command=grasp.closed)
    if isinstance(up, str):
        return None, f"{arm} lift: the straight line up from the grasp collides ({up})"
    return ArmOption(arm, index, grasp, pre.q, at.q, lift.q, descend, up), ""


def line(
    run: Execution,
    arm: str,
    qa: FloatArray,
    qb: FloatArray,
    Xa: RigidTransform,
    Xb: RigidTransform,
    opening: float,
    state: SceneState,
    shelf: ShelfPose,
    *,
    command: float | None = None,
    target: Obstacle | None = None,
) -> tuple[FloatArray, ...] | str:
    """Via points (the arm's 9 rows, fingers at `command`, default `opening`) keeping the
    gripper on the straight line Xa -> Xb, or why there are none: what the line meets
    (checked with the fingers at `opening`), or that it strays into `target`, the object
    it approaches (not in `state`)."""
    try:
        via = straight_line_via(run.scene, arm, qa, qb, Xa, Xb, shelf=shelf, opening=opening, state=state)
    except PlanningError as err:
        return err.reason
    rows = run.scene.arm_rows(arm)
    polyline = np.array([q[rows] for q in [qa, *via, qb]])
    polyline[:, 7:] = 0.5 * opening
    run.scene.set_state(state, arm)
    # Checked as one batch: nearly every line is free, so an early stop would spare little.
    step = run.params.motion.planner.edge_step / 2
    if first_collision_batch(polyline, run.scene.arm_batch_validity(arm, qa), step=step) is not None:
        return first_contact(run.scene, arm, qa, polyline, run.scene.arm_validity(arm, qa)) or "a grazing contact"
    if target is not None:
        stray = strays_into(run.scene, arm, qa, polyline, Xa, Xb, state=state, target=target)
        if stray is not None:
            return stray
    polyline[:, 7:] = 0.5 * (opening if command is None else command)
    return tuple(polyline[1:-1])


def place_solution(
    run: Execution,
    option: ArmOption,
    placed: Footprint,
    support: Support,
    turn: float,
    others: list[ObjectEstimate],
    shelf: ShelfPose,
) -> PlaceSolution | str:
    """IK for the place, pre-place and retreat poses of one arm option, and the free
    straight lines down to the place and back up; or why not: "out of reach" when no
    configuration reaches the place pose, "blocked" otherwise."""
    gp = run.params.grasp
    grasp = option.grasp
    arm = option.arm
    X_place = place_pose(grasp, [placed.x, placed.y], support.z, turn, gp)
    X_pre = RigidTransform(X_place.rotation(), X_place.translation() + [0.0, 0.0, gp.approach_height])
    obstacles = tuple(o.obstacle() for o in others)
    held = SceneState(obstacles, grasp.held(shrink=run.params.held_shrink))
    free = SceneState(obstacles)
    # Holding, the fingers rest on the object's sides (`across`), not where commanded.
    # Many candidates are screened: no slow repair of colliding solutions here.
    at = run.scene.solve_ik(arm, X_place, shelf=shelf, q_seed=option.q_lift, opening=grasp.across, state=held,
                             restarts=1, repair=False)
    if not at.success:
        # Colliding with its own body is as good as out of reach; other turns won't help.
        blocked = at.failure == COLLIDES
        return "blocked" if blocked else "out of reach"
    # Holding first, then released: each scene once (changing the checker's shapes costs
    # milliseconds).
    pre = run.scene.solve_ik(arm, X_pre, shelf=shelf, q_seed=at.q, opening=grasp.across, state=held, restarts=0)
    if not pre.success:
        return "blocked"
    lower = line(run, arm, pre.q, at.q, X_pre, X_place, grasp.across, held, shelf, command=grasp.closed)
    if isinstance(lower, str):
        return "blocked"
    # Open fingers around the placed object must not touch the others.
    release = run.rules.release_opening(grasp)
    released = at.q.copy()
    released[run.scene.arm_rows(arm)[7:]] = 0.5 * release
    run.scene.set_state(free, arm)
    if not run.scene.is_free(released):
        return "blocked"
    retreat = run.scene.solve_ik(arm, X_pre, shelf=shelf, q_seed=at.q, opening=release, state=free, restarts=0)
    if not retreat.success:
        return "blocked"
    up = line(run, arm, at.q, retreat.q, X_place, X_pre, release, free, shelf)
    if isinstance(up, str):
        return "blocked"
    return PlaceSolution(at.q, pre.q, retreat.q, lower, up)


def carriers_of(run: Execution, estimate: ObjectEstimate, around: Sequence[ObjectEstimate],
             shelf: ShelfPose) -> list[Carrier]:
    """The arms that reach the object's first grasp from home, among `around` (the
    grasp pose by IK only: a cheap screen)."""
    try:
        grasp = grasp_candidates(estimate, run.params.grasp)[0]
    except GraspError:
        return []
    free = SceneState(tuple(o.obstacle() for o in around))
    out = []
    for arm in run.world.arms:
        at = run.scene.solve_ik(arm, grasp.X_WG, shelf=shelf, q_seed=run.q_home, opening=grasp.opening,
                                 state=free, restarts=0, repair=False)
        if at.success:
            out.append(Carrier(arm, grasp, at.q))
    return out


def reaches_place(
    run: Execution,
    options: Sequence[Carrier],
    estimate: ObjectEstimate,
    placed: Footprint,
    support: Support,
    around: Sequence[ObjectEstimate],
    shelf: ShelfPose,
) -> bool:
    """Whether an arm of `options` has a collision-free configuration that sets the
    object down at `placed` among `around` (the place pose only: a cheap screen)."""
    obstacles = tuple(o.obstacle() for o in around)
    for option in options:
        X_place = place_pose(option.grasp, [placed.x, placed.y], support.z, placed.yaw - estimate.yaw,
                             run.params.grasp)
        held = SceneState(obstacles, option.grasp.held(shrink=run.params.held_shrink))
        if run.scene.solve_ik(option.arm, X_place, shelf=shelf, q_seed=option.q_lift, opening=option.grasp.across,
                               state=held, restarts=0, repair=False).success:
            return True
    return False


def hand_of(run: Execution,
            options: Sequence[ArmOption | Carrier]) -> tuple[float, float, float, float, float] | None:
    """The open fingers' rectangle in the object's frame for the grasps of `options`."""
    return run.rules.open_hand([o.grasp for o in options])


def spot_key(fp: Footprint) -> tuple[float, float, float]:
    return (round(fp.x, 6), round(fp.y, 6), round(fp.yaw, 6))
