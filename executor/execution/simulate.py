"""Run a plan in simulation with contact physics: the fingers' opening tells a slipped or
dropped object, after which the arm backs off and goes home; the way the hand carried it."""

import dataclasses
import time

import numpy as np
import numpy.typing as npt
from pydrake.math import RigidTransform

from executor.execution.params import ExecutionFailure
from executor.execution.perceive import perceive, shelf_of
from executor.execution.plan import PickPlacePlan
from executor.execution.state import Execution
from executor.motion.collision import Obstacle, SceneState
from executor.motion.grasping import estimate_object
from executor.motion.moves import Move, plan_motion
from executor.motion.planning import PlanningError
from executor.motion.timing import to_piecewise_polynomial

FloatArray = npt.NDArray[np.float64]


class Abort(Exception):
    """The execution cannot go on (the arm is stuck away from home); `stage` is the
    report's stage of the object it happened to ("path", or "perceive")."""

    def __init__(self, reason: str, *, stage: str = "path") -> None:
        super().__init__(reason)
        self.stage = stage


def advance(run: Execution, t: float) -> None:
    """Simulate on to time `t` (s), keeping the tally of simulated and wall-clock time."""
    t0 = time.perf_counter()
    start = run.context.get_time()
    run.simulator.AdvanceTo(t)
    run.simulation_wall_s += time.perf_counter() - t0
    run.simulated_s += run.context.get_time() - start


def settle(run: Execution) -> None:
    """Simulate until the objects come to rest (at most `settle_time`), keeping the tally."""
    t0 = time.perf_counter()
    start = run.context.get_time()
    run.world.settle(run.simulator, max_time=run.params.settle_time)
    run.simulation_wall_s += time.perf_counter() - t0
    run.simulated_s += run.context.get_time() - start


def run_plan(run: Execution, plan: PickPlacePlan) -> str | None:
    """Simulate a plan; None when it went through, else why the grasp failed (the arm
    is then back at home and the fingers open)."""
    run.runs += 1
    motion = plan.motion
    t0 = run.context.get_time() + run.params.start_delay
    trajectory = to_piecewise_polynomial(dataclasses.replace(motion.path, t=motion.path.t + t0))
    run.world.set_trajectory(run.context, trajectory, arm=plan.arm)
    grasp = plan.grasp
    # Held: the fingers stopped at the object's sides; empty: they closed past them.
    threshold = grasp.closed + 0.5 * (grasp.across - grasp.closed)
    for check, what in (("lift", "after lifting"), ("lower", "on arrival at the place")):
        advance(run, t0 + motion.ends[check])
        opening = finger_opening(run, plan.arm)
        if opening < threshold:
            reason = (f"the fingers closed to {opening * 100:.1f} cm {what} (the object is "
                      f"{grasp.across * 100:.1f} cm across): the grasp slipped or dropped it")
            recover(run, plan)
            return reason
    advance(run, t0 + motion.duration)
    return None


def finger_opening(run: Execution, arm: str) -> float:
    """How far (m) the arm's fingers are open now, in simulation."""
    q = run.world.robot_positions(run.context)
    return float(q[run.world.command_rows(arm)[7:]].sum())


def hand_way(run: Execution, plan: PickPlacePlan, start_xy: FloatArray, *, points: int = 60) -> FloatArray:
    """Where the hand carried the object in `plan` ((k, 2) points in W, from `start_xy`
    to the target): a dropped object lies somewhere under that way, which may bend far
    from the straight line (a hand takes the way by its own side)."""
    q = np.asarray(plan.q_start, dtype=np.float64).copy()
    rows = run.scene.arm_rows(plan.arm)
    motion = plan.motion
    # Held from the lift to the release.
    held = (motion.path.t >= motion.starts["lift"]) & (motion.path.t <= motion.starts["release"])
    carried = motion.path.q[held]
    samples = carried[np.linspace(0, len(carried) - 1, min(points, len(carried))).astype(int)]
    way = [np.asarray(start_xy, dtype=np.float64)]
    for q_arm in samples:
        q[rows] = q_arm
        way.append(run.scene.gripper_pose(plan.arm, q).translation()[:2])
    way.append(np.array(plan.target[:2]))
    return np.array(way)


def recover(run: Execution, plan: PickPlacePlan) -> None:
    """After a failed grasp: open the fingers, back off straight up, go home."""
    arm = plan.arm
    rows = run.scene.arm_rows(arm)
    q_now = run.world.robot_positions(run.context)
    q_command = q_now.copy()
    q_command[rows[7:]] = 0.5 * plan.grasp.opening
    try:
        state = perceive(run)
        shelf = shelf_of(run, state)
    except ExecutionFailure as err:
        raise Abort(f"after a failed grasp the {arm} arm's way home is unknown: {err.reason}",
                     stage=err.stage) from None
    obstacles = tuple(estimate_object(b, run.scenario, (shelf.x, shelf.y, shelf.yaw)).obstacle()
                      for b in state.beliefs)
    X_now = run.scene.gripper_pose(arm, q_now)
    X_up = RigidTransform(X_now.rotation(), X_now.translation() + [0.0, 0.0, run.params.grasp.approach_height])
    up = run.scene.solve_ik(arm, X_up, shelf=shelf, q_seed=q_command, opening=plan.grasp.opening,
                             state=SceneState())
    # The camera sees the arm, still down at the object, as objects: what the arm
    # occupies where the way home starts is the arm itself (or what slipped from it).
    obstacles = clear_of(run, arm, up.q if up.success else q_command, obstacles)
    moves = [Move("release", q_command[rows], SceneState(), run.params.motion.finger_speed, dwell=0.2,
                  check=False)]
    if up.success:
        moves.append(Move("back off", up.q[rows], SceneState(), run.params.motion.contact_speed, check=False))
    home = run.q_home[rows].copy()
    home[7:] = 0.5 * plan.grasp.opening
    moves.append(Move("home", home, SceneState(obstacles), run.params.motion.transit_speed, plan=True))
    moves.append(Move("rest", run.q_home[rows], SceneState(obstacles), run.params.motion.finger_speed))
    t_plan = time.perf_counter()
    run.plan_counter += 1
    try:
        motion = plan_motion(run.scene, arm, q_command, moves, shelf=shelf, seed=run.seed * 1000 + run.plan_counter)
    except PlanningError as err:
        raise Abort(f"the {arm} arm could not return home after a failed grasp: {err}") from None
    finally:
        run.planning_s += time.perf_counter() - t_plan
    t0 = run.context.get_time() + run.params.start_delay
    trajectory = to_piecewise_polynomial(dataclasses.replace(motion.path, t=motion.path.t + t0))
    run.world.set_trajectory(run.context, trajectory, arm=arm)
    advance(run, t0 + motion.duration)
    settle(run)


def clear_of(run: Execution, arm: str, q: FloatArray, obstacles: tuple[Obstacle, ...]) -> tuple[Obstacle, ...]:
    """The obstacles that the robot at `q` does not overlap (all of them when `q`
    collides without any)."""
    run.scene.set_state(SceneState(), arm)
    if not run.scene.is_free(q):
        return obstacles
    run.scene.set_state(SceneState(obstacles), arm)
    if run.scene.is_free(q):
        return obstacles
    kept = []
    for obstacle in obstacles:
        run.scene.set_state(SceneState((obstacle,)), arm)
        if run.scene.is_free(q):
            kept.append(obstacle)
    return tuple(kept)
