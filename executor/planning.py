"""Collision-free joint paths: OMPL's RRTConnect with path simplification.

pydrake has no sampling-based planner, so the planner is OMPL (its 2.0 Python API) over
a validity function, in the product Drake's `SceneGraphCollisionChecker`. OMPL checks an
edge at a resolution given as a fraction of the space's extent; we set it from an
absolute joint step so edges are checked as finely as the dense re-check will be.
Every failure raises `PlanningError` naming the stage and the reason.
"""

import dataclasses
from collections.abc import Callable

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
Validity = Callable[[FloatArray], bool]


class PlanningError(RuntimeError):
    """A stage of planning failed.

    Attributes:
        stage: which stage ("ik:pregrasp", "path:transit", "timing", "check", ...).
        reason: why, for people.
    """

    def __init__(self, stage: str, reason: str) -> None:
        self.stage = stage
        self.reason = reason
        super().__init__(f"{stage}: {reason}")


@dataclasses.dataclass(frozen=True)
class PlannerParams:
    """Parameters of the path planner.

    Attributes:
        time_limit: seconds RRTConnect may search.
        simplify_time: seconds for path simplification (shortcutting).
        edge_step: joint-space step (rad, max-norm over the space's extent) at which edges
            are collision-checked.
        range: RRTConnect's maximum extension per step (rad).
    """

    time_limit: float = 2.0
    simplify_time: float = 0.3
    edge_step: float = 0.02
    range: float = 0.5


def edge_is_free(a: FloatArray, b: FloatArray, is_free: Validity, *, step: float) -> bool:
    """Whether every configuration on the straight edge a -> b (sampled at most `step`
    apart in every joint) is free."""
    n = max(1, int(np.ceil(np.max(np.abs(b - a)) / step)))
    return all(is_free(a + (b - a) * (k / n)) for k in range(n + 1))


def plan_path(
    q_start: npt.ArrayLike,
    q_goal: npt.ArrayLike,
    is_free: Validity,
    lower: npt.ArrayLike,
    upper: npt.ArrayLike,
    *,
    seed: int,
    params: PlannerParams = PlannerParams(),
    stage: str = "path",
) -> FloatArray:
    """A collision-free piecewise-linear joint path from `q_start` to `q_goal`.

    The straight edge is tried first (most approach and retreat moves are free); otherwise
    RRTConnect searches and the solution is simplified.

    Args:
        q_start, q_goal: joint vectors of shape (d,).
        is_free: validity of one configuration (True when collision-free).
        lower, upper: joint limits, shape (d,).
        seed: seeds OMPL's random generator, so the same query gives the same path.
        params: planner parameters.
        stage: name used in errors.

    Returns:
        Waypoints of shape (n >= 2, d), from start to goal.

    Raises:
        PlanningError: an endpoint is in collision or outside the limits, or no path was
            found within the time limit.
    """
    a, b = np.asarray(q_start, dtype=np.float64), np.asarray(q_goal, dtype=np.float64)
    lo, hi = np.asarray(lower, dtype=np.float64), np.asarray(upper, dtype=np.float64)
    for name, q in (("start", a), ("goal", b)):
        if np.any(q < lo - 1e-9) or np.any(q > hi + 1e-9):
            bad = np.flatnonzero((q < lo - 1e-9) | (q > hi + 1e-9)).tolist()
            raise PlanningError(stage, f"the {name} configuration is outside the joint limits at joints {bad}")
        if not is_free(q):
            raise PlanningError(stage, f"the {name} configuration is in collision")
    if edge_is_free(a, b, is_free, step=params.edge_step):
        return np.vstack([a, b])
    return _rrt_connect(a, b, is_free, lo, hi, seed=seed, params=params, stage=stage)


def _rrt_connect(
    a: FloatArray, b: FloatArray, is_free: Validity, lo: FloatArray, hi: FloatArray, *, seed: int,
    params: PlannerParams, stage: str,
) -> FloatArray:
    from ompl import base as ob
    from ompl import geometric as og
    from ompl import util as ou

    ou.setLogLevel(ou.LogLevel.LOG_WARN)
    ou.RNG.setSeed(int(seed) % (2**31 - 1) + 1)
    d = len(a)
    space = ob.RealVectorStateSpace(d)
    bounds = ob.RealVectorBounds(d)
    for i in range(d):
        bounds.setLow(i, float(lo[i]))
        bounds.setHigh(i, float(hi[i]))
    space.setBounds(bounds)
    setup = og.SimpleSetup(space)

    def valid(state) -> bool:
        # OMPL needs a Python bool: a numpy.bool_ raises std::bad_cast inside solve().
        return bool(is_free(np.array([state[i] for i in range(d)])))

    setup.setStateValidityChecker(valid)
    info = setup.getSpaceInformation()
    info.setStateValidityCheckingResolution(params.edge_step / space.getMaximumExtent())
    start, goal = space.allocState(), space.allocState()
    for i in range(d):
        start[i], goal[i] = float(a[i]), float(b[i])
    setup.setStartAndGoalStates(start, goal)
    planner = og.RRTConnect(info)
    planner.setRange(params.range)
    setup.setPlanner(planner)
    setup.solve(params.time_limit)
    if not setup.haveExactSolutionPath():
        raise PlanningError(stage, f"RRTConnect found no collision-free path within {params.time_limit:g} s")
    setup.simplifySolution(params.simplify_time)
    path = setup.getSolutionPath()
    waypoints = np.array([[path.getState(k)[i] for i in range(d)] for k in range(path.getStateCount())])
    waypoints[0], waypoints[-1] = a, b
    return waypoints


def first_collision(q: npt.ArrayLike, is_free: Validity, *, step: float = 0.01) -> int | None:
    """Dense check of a sampled trajectory: the index of the first sample from which the
    motion (including between samples, at most `step` apart per joint) is in collision,
    or None when it is free throughout."""
    Q = np.asarray(q, dtype=np.float64)
    if not is_free(Q[0]):
        return 0
    for k in range(1, len(Q)):
        if not edge_is_free(Q[k - 1], Q[k], is_free, step=step):
            return k - 1
    return None
