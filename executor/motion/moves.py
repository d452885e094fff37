"""Moves of one arm, planned, timed and densely checked into one trajectory.

`plan_motion` turns a sequence of `Move`s (a path to plan, or a straight edge, each with
its collision scene and speed) into one timed trajectory of one arm's 7 joints and 2
fingers: OMPL's RRTConnect + simplification per move (executor.motion.planning), ruckig
rest-to-rest per edge with phase synchronisation (executor.motion.timing), then a dense
check of the timed motion against the move's own scene (the only check of a straight move;
a planned one's edges were checked by the planner too). Every failure raises
`PlanningError` with the stage ("path:transit", "check:lower", ...).
"""

import dataclasses
import math
from collections.abc import Callable, Sequence

import numpy as np
import numpy.typing as npt
from pydrake.math import RigidTransform

from executor.motion.collision import Obstacle, SceneState
from executor.motion.planning import PlanningError, densify, first_collision_batch, plan_path
from executor.motion.scene import PlanningScene
from executor.motion.timing import TimedPath, TimingError, time_path
from executor.world.tasks import ShelfPose

FloatArray = npt.NDArray[np.float64]


@dataclasses.dataclass(frozen=True, eq=False)
class Move:
    """One step of a motion.

    Attributes:
        name: what it does ("approach", "descend", "close", "lift", "transit", ...).
        goal: the 9 rows (7 joints, 2 fingers) it ends at.
        state: the collision scene during the move.
        share: share of the model's limits it moves at.
        plan: True to plan a path (RRTConnect when the straight edge is not free); False
            for a straight edge (it is still checked).
        via: intermediate waypoints of a straight move (e.g. IK points on a vertical line);
            of a planned move, a polyline tried before searching.
        dwell: seconds to hold still at the end (e.g. for the fingers to settle).
        check: whether the move is collision-checked (False for the fingers closing on the
            object, which is in contact by design).
        check_opening: the fingers' opening (m) to collision-check with instead of the
            commanded one: fingers commanded inside a held object stop at its sides.
    """

    name: str
    goal: FloatArray
    state: SceneState
    share: float
    plan: bool = False
    via: tuple[FloatArray, ...] = ()
    dwell: float = 0.0
    check: bool = True
    check_opening: float | None = None


@dataclasses.dataclass(frozen=True, eq=False)
class TimedMotion:
    """A timed trajectory of one arm's 9 rows, made of named moves.

    Attributes:
        arm: the arm.
        path: the samples, times from 0.
        moves: the move names, in order.
        ends: the time at which each move (including its dwell) ends, by name.
        starts: the time at which each move starts, by name.
        waypoints: each move's joint waypoints (k, 9), by name.
    """

    arm: str
    path: TimedPath
    moves: tuple[str, ...]
    starts: dict[str, float]
    ends: dict[str, float]
    waypoints: dict[str, FloatArray]

    @property
    def duration(self) -> float:
        return self.path.duration


def plan_motion(
    scene: PlanningScene,
    arm: str,
    q_start: npt.ArrayLike,
    moves: Sequence[Move],
    *,
    shelf: ShelfPose,
    seed: int,
) -> TimedMotion:
    """Plan, time and densely check a sequence of moves of one arm.

    Args:
        scene: the planning scene.
        arm: the arm that moves; the other stays at its positions in `q_start`.
        q_start: the robot's positions (18, ordered as command_names) at the start.
        moves: the moves, each starting where the previous ended.
        shelf: the perceived shelf pose.
        seed: seeds OMPL (each planned move gets seed + its index).

    Returns:
        The timed motion.

    Raises:
        PlanningError: stage "path:<move>" when no path is found, "timing:<move>" when
            ruckig rejects an edge, "check:<move>" when the dense check finds a collision.
    """
    rows = scene.arm_rows(arm)
    q_base = np.asarray(q_start, dtype=np.float64).copy()
    scene.set_shelf(shelf)
    current = q_base[rows].copy()
    times, qs, vs, accs = [np.array([0.0])], [current[None]], [np.zeros((1, 9))], [np.zeros((1, 9))]
    starts, ends, waypoints = {}, {}, {}
    corners: list[FloatArray] = [np.array([0.0])]
    clock = 0.0
    dt = scene.params.sample_dt
    for k, move in enumerate(moves):
        scene.set_state(move.state, arm)
        path, timed = _plan_and_time(scene, arm, q_base, current, move, seed=seed + k)
        starts[move.name] = clock
        waypoints[move.name] = path
        corners.append(clock + timed.waypoint_times)
        times.append(clock + timed.t[1:])
        qs.append(timed.q[1:])
        vs.append(timed.v[1:])
        accs.append(timed.a[1:])
        clock += timed.duration
        if move.dwell > 0:
            hold = np.arange(dt, move.dwell + 1e-9, dt)
            times.append(clock + hold)
            qs.append(np.tile(path[-1], (len(hold), 1)))
            vs.append(np.zeros((len(hold), 9)))
            accs.append(np.zeros((len(hold), 9)))
            clock += float(hold[-1]) if len(hold) else 0.0
        ends[move.name] = clock
        current = path[-1].copy()
    t = np.concatenate(times)
    q = np.vstack(qs)
    # Moves of zero length leave repeated times; keep the first sample of each time.
    keep = np.concatenate([[True], np.diff(t) > 1e-9])
    path = TimedPath(t=t[keep], q=q[keep], v=np.vstack(vs)[keep], a=np.vstack(accs)[keep],
                     waypoint_times=np.unique(np.concatenate(corners)))
    return TimedMotion(arm, path, tuple(m.name for m in moves), starts, ends, waypoints)


def _plan_and_time(
    scene: PlanningScene, arm: str, q_base: FloatArray, current: FloatArray, move: Move, *, seed: int
) -> tuple[FloatArray, TimedPath]:
    """One move's path and timing, densely checked. A planned move tries its via polyline
    first, then searches; one whose timed path fails the dense check (a grazing contact
    between OMPL's edge checks) is searched again."""
    stage = move.name
    valid_as_commanded = scene.arm_validity(arm, q_base)
    batch_as_commanded = scene.arm_batch_validity(arm, q_base)
    if move.check_opening is None:
        valid, batch_valid = valid_as_commanded, batch_as_commanded
    else:
        fingers = np.full(2, 0.5 * move.check_opening)

        def valid(q9: FloatArray) -> bool:
            return valid_as_commanded(np.concatenate([q9[:7], fingers]))

        def batch_valid(Q9: FloatArray) -> npt.NDArray[np.bool_]:
            Q = np.array(Q9, dtype=np.float64)
            Q[:, 7:] = fingers
            return batch_as_commanded(Q)

    goal = np.asarray(move.goal, dtype=np.float64)
    if move.plan and not np.allclose(goal[7:], current[7:]):
        raise ValueError(f"move {move.name!r}: a planned move keeps the fingers still")
    polyline = np.vstack([current, *move.via, goal])
    # The polyline is checked by the dense check of its timed samples alone: between the
    # waypoints the motion runs straight (phase synchronisation), so those samples lie on
    # its edges, as finely spaced as an edge check would space them.
    polyline_free = True
    searches = 0
    while True:
        if polyline_free:
            path = polyline
        else:
            path = _search(scene, arm, valid, current, goal, seed=seed, stage=stage)
            searches += 1
        try:
            timed = time_path(path, scene.limits(arm, move.share), dt=scene.params.sample_dt)
        except TimingError as err:
            raise PlanningError(f"timing:{stage}", str(err)) from None
        if not move.check:
            return path, timed
        # The timed samples at the waypoints are where the motion turns; between them it
        # runs straight, which lets the check skip samples closer than its step.
        corners = np.searchsorted(timed.t, timed.waypoint_times - 1e-9)
        hit = first_collision_batch(timed.q, batch_valid, step=scene.params.dense_step,
                                    corners=np.clip(corners, 0, len(timed.t) - 1))
        if hit is None:
            return path, timed
        if not move.plan:
            contact = first_contact(scene, arm, q_base, polyline, valid)
            if contact is not None:
                raise PlanningError(f"path:{stage}", f"the straight move collides with the scene: {contact}")
        if not move.plan or searches > scene.params.replans:
            raise PlanningError(
                f"check:{stage}", f"the timed trajectory collides at {timed.t[hit]:.2f} s into the move"
                + (f" (after {searches} searches)" if searches else "")
            )
        polyline_free = False


def strays_into(
    scene: PlanningScene,
    arm: str,
    q_base: FloatArray,
    polyline: FloatArray,
    X_from: RigidTransform,
    X_to: RigidTransform,
    *,
    state: SceneState,
    target: Obstacle,
) -> str | None:
    """Whether the gripper, moving along a straight line's via polyline (the arm's 9 rows,
    densely), strays from the line X_from -> X_to by more than `params.stray_tolerance`
    and meets `target` there, and where; None otherwise.

    A line is checked without the object it approaches (the fingers close around it at its
    end), so a line whose IK solutions lie on two branches of the arm (half a wrist turn
    apart, say), and which the splits of `straight_line_via` could not straighten, would
    loop the hand through that object unseen. On the line the hand only meets the object
    as intended; off it, it must clear it.
    """
    p_from, p_to = X_from.translation(), X_to.translation()
    points, _ = densify(polyline, step=scene.params.dense_step)
    rows = scene.arm_rows(arm)
    q = np.asarray(q_base, dtype=np.float64).copy()
    strayed, distances = [], []
    for point in points:
        q[rows] = point
        off = _from_segment(scene.gripper_pose(arm, q).translation(), p_from, p_to)
        if off > scene.params.stray_tolerance:
            strayed.append(point)
            distances.append(off)
    if not strayed:
        return None
    scene.set_state(SceneState(state.obstacles + (target,), state.held), arm)
    free = scene.arm_batch_validity(arm, q_base)(np.array(strayed))
    if bool(np.all(free)):
        return None
    k = int(np.flatnonzero(~free)[0])
    return (f"the hand strays {distances[k] * 1000:.0f} mm from the straight line and meets the object it "
            f"approaches there")


def first_contact(
    scene: PlanningScene, arm: str, q_base: FloatArray, polyline: FloatArray, valid: Callable[[FloatArray], bool]
) -> str | None:
    """What the first colliding configuration along a polyline (checked at half the planner's
    edge step) touches, or None when none of those configurations collides."""
    points, _ = densify(polyline, step=scene.params.planner.edge_step / 2)
    q = np.asarray(q_base, dtype=np.float64).copy()
    for point in points:
        if not valid(point):
            q[scene.arm_rows(arm)] = point
            return scene.collision_detail(q)
    return None


def _search(
    scene: PlanningScene, arm: str, valid: Callable[[FloatArray], bool], current: FloatArray, goal: FloatArray, *,
    seed: int, stage: str,
) -> FloatArray:
    """A collision-free path of the arm's 7 joints (RRTConnect), the fingers held still."""
    rows = scene.arm_rows(arm)
    fingers = current[7:]

    def valid7(q7: FloatArray) -> bool:
        return valid(np.concatenate([q7, fingers]))

    path7 = plan_path(current[:7], goal[:7], valid7, scene.lower[rows[:7]], scene.upper[rows[:7]], seed=seed,
                      params=scene.params.planner, stage=f"path:{stage}")
    return np.column_stack([path7, np.tile(fingers, (len(path7), 1))])


def straight_line_via(
    scene: PlanningScene,
    arm: str,
    q_from: FloatArray,
    q_to: FloatArray,
    X_from: RigidTransform,
    X_to: RigidTransform,
    *,
    shelf: ShelfPose,
    opening: float,
    state: SceneState,
    depth: int = 3,
) -> list[FloatArray]:
    """Intermediate robot configurations that keep the gripper near the straight line
    X_from -> X_to when moving in joint space from q_from to q_to (both 18-vectors).

    The joint-space edge is split at IK midpoints until the gripper strays less than
    `params.straight_tolerance` from the line at each edge's middle.

    Raises:
        PlanningError: stage "ik:line" when a midpoint has no IK solution.
    """
    tolerance = scene.params.straight_tolerance
    p_from, p_to = X_from.translation(), X_to.translation()

    x_line = X_from.rotation().matrix()[:, 0]

    def off_line(q: FloatArray) -> float:
        X = scene.gripper_pose(arm, q)
        # A turn of the hand about its approach axis sweeps the fingers sideways: 1 rad
        # counts as 5 cm (the fingers' reach from G), modulo the hand's half-turn symmetry.
        turn = math.acos(min(1.0, abs(float(X.rotation().matrix()[:, 0] @ x_line))))
        return max(_from_segment(X.translation(), p_from, p_to), 0.05 * turn)

    def split(qa: FloatArray, qb: FloatArray, Xa: RigidTransform, Xb: RigidTransform, level: int) -> list[FloatArray]:
        if level >= depth or off_line(0.5 * (qa + qb)) <= tolerance:
            return []
        p_mid = 0.5 * (Xa.translation() + Xb.translation())
        X_mid = RigidTransform(Xa.rotation(), p_mid)
        result = scene.solve_ik(arm, X_mid, shelf=shelf, q_seed=0.5 * (qa + qb), opening=opening, state=state,
                                restarts=0)
        if not result.success:
            raise PlanningError("ik:line", f"no IK solution on the straight line at {np.round(p_mid, 3).tolist()}: "
                                f"{result.reason}")
        q_mid = result.q
        return split(qa, q_mid, Xa, X_mid, level + 1) + [q_mid] + split(q_mid, qb, X_mid, Xb, level + 1)

    return split(np.asarray(q_from, dtype=np.float64), np.asarray(q_to, dtype=np.float64), X_from, X_to, 0)


def _from_segment(p: FloatArray, p_from: FloatArray, p_to: FloatArray) -> float:
    """Distance (m) of point p from the segment p_from -> p_to."""
    d = p_to - p_from
    s = float(np.clip((p - p_from) @ d / max(d @ d, 1e-12), 0.0, 1.0))
    return float(np.linalg.norm(p - (p_from + s * d)))


def joint_distance(a: npt.ArrayLike, b: npt.ArrayLike) -> float:
    """Length (rad) of the straight joint-space edge a -> b, the motion-length measure."""
    return float(np.linalg.norm(np.asarray(b, dtype=np.float64) - np.asarray(a, dtype=np.float64)))
