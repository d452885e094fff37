"""Perceive: what the camera sees now, the shelf's pose in it, the perceived objects as
manipulation sees them, and (for grading only) the simulator's names of the beliefs."""

import numpy as np
from scipy.optimize import linear_sum_assignment

from executor.execution.params import ExecutionFailure
from executor.execution.state import Execution
from executor.motion.grasping import GraspError, ObjectEstimate, estimate_object
from executor.world.tasks import ShelfPose
from perception.state import WorldState


def perceive(run: Execution) -> WorldState:
    """What the camera sees now; a lost frame is captured again.

    Raises:
        ExecutionFailure: at "perceive", when `capture_attempts` frames in a row were lost.
    """
    attempts = run.params.capture_attempts
    for attempt in range(attempts):
        frame = run.camera.capture(run.context)
        if frame is not None:
            break
        run.issues.append(f"camera: frame {run.camera.captured} lost at t = {run.context.get_time():.2f} s"
                           + ("; captured again" if attempt < attempts - 1 else ""))
    else:
        raise ExecutionFailure("perceive", f"the camera lost {attempts} frames in a row at t = "
                               f"{run.context.get_time():.2f} s, so the scene was not seen")
    rgb, depth = frame
    state = run.perceiver.perceive(rgb, depth, time=run.context.get_time())
    for issue in state.issues:
        if issue not in run.issues:
            run.issues.append(issue)
    return state


def shelf_of(run: Execution, state: WorldState) -> ShelfPose:
    """The shelf's pose as perceived from its marker.

    Raises:
        ExecutionFailure: at "perceive", when the marker was not seen.
    """
    pose = state.landmarks.get("shelf")
    if pose is None:
        raise ExecutionFailure("perceive", "the shelf marker was not seen, so the shelf's pose is unknown")
    return ShelfPose(*pose)


def object_estimates(run: Execution, state: WorldState, shelf: ShelfPose) -> dict[str, ObjectEstimate]:
    """The perceived objects as manipulation sees them, by belief id (those that cannot
    be estimated left out)."""
    out = {}
    for belief in state.beliefs:
        try:
            out[belief.id] = estimate_object(belief, run.scenario, (shelf.x, shelf.y, shelf.yaw),
                                             params=run.params.grasp)
        except GraspError:
            continue
    return out


def truth_names(run: Execution, state: WorldState) -> dict[str, str]:
    """Belief id -> the simulator's name of the object (nearest, within 3 cm): grading only."""
    poses = {n: X.translation()[:2] for n, X in run.world.object_poses(run.context).items()}
    names = list(poses)
    beliefs = list(state.beliefs)
    if not names or not beliefs:
        return {}
    cost = np.array([[np.hypot(*(b.values["location"] - poses[n])) for n in names] for b in beliefs])
    rows, cols = linear_sum_assignment(np.where(cost <= 0.03, cost, 1e6))
    return {beliefs[r].id: names[c] for r, c in zip(rows, cols) if cost[r, c] <= 0.03}
