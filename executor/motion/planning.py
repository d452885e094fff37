"""Collision-free joint paths: OMPL's RRTConnect with path simplification.

pydrake has no sampling-based planner, so the planner is OMPL (its 2.0 Python API) over
a validity function, in the product Drake's `SceneGraphCollisionChecker`. OMPL checks an
edge at a resolution given as a fraction of the space's extent; we set it from an
absolute joint step so edges are checked as finely as the dense re-check will be.
Every failure raises `PlanningError` naming the stage and the reason.

Determinism: OMPL draws every planner's random seed from one process-wide generator
(`ompl.util.RNG.setSeed`). `seed_ompl` re-seeds it before every query (OMPL logs an error
that sampling is no longer deterministic once seeds were drawn, which is silenced: a
planner created right after the re-seed draws the same seed every time), so a path
depends only on its query and seed, not on what the process planned before: the same
scene plans the same in a fresh process, after other scenes, or on a Ray worker.
Simplification is a deterministic greedy shortcut (`shortcut`), not OMPL's randomised
simplifier run for a wall-clock time, so that the machine's speed does not change the result.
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
        simplify: whether the found path is simplified (greedy shortcuts, `shortcut`).
        edge_step: joint-space step (rad, Euclidean for OMPL's edge checks, per joint for
            the straight-edge test) at which edges are collision-checked.
        range: RRTConnect's maximum extension per step (rad).
        retries: further searches when every path found fails the re-check of its edges.
    """

    time_limit: float = 2.0
    simplify: bool = True
    edge_step: float = 0.02
    range: float = 0.5
    retries: int = 2


def seed_ompl(seed: int) -> int:
    """Re-seed OMPL's process-wide generator, so that the next planner created samples
    the same sequence for the same seed; returns OMPL's seed (1 .. 2**31 - 1)."""
    from ompl import util as ou

    value = int(seed) % (2**31 - 1) + 1
    ou.setLogLevel(ou.LogLevel.LOG_NONE)
    ou.RNG.setSeed(value)
    ou.setLogLevel(ou.LogLevel.LOG_WARN)
    return value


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
        seed: seeds OMPL's random generator for this query (see `seed_ompl`); a repeated
            search after a clipped path uses the next seeds.
        params: planner parameters.
        stage: name used in errors.

    Returns:
        Waypoints of shape (n >= 2, d), from start to goal; every edge is free at points
        `params.edge_step / 2` apart in every joint.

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
    if edge_is_free(a, b, is_free, step=params.edge_step / 2):
        return np.vstack([a, b])
    for attempt in range(params.retries + 1):
        simplified, raw = _rrt_connect(a, b, is_free, lo, hi, seed=seed + attempt, params=params, stage=stage)
        # OMPL checks edges at points edge_step apart (Euclidean); a shortcut may clip a
        # corner between them. Keep a path whose every edge passes at half that step, per joint.
        for path in (simplified, raw):
            if all(edge_is_free(p, q, is_free, step=params.edge_step / 2) for p, q in zip(path[:-1], path[1:])):
                return path
    raise PlanningError(stage, f"every path RRTConnect found clips an obstacle between its edge checks "
                        f"({params.retries + 1} searches)")


def _rrt_connect(
    a: FloatArray, b: FloatArray, is_free: Validity, lo: FloatArray, hi: FloatArray, *, seed: int,
    params: PlannerParams, stage: str,
) -> tuple[FloatArray, FloatArray]:
    """The simplified path and the path as found (both with exact endpoints)."""
    from ompl import base as ob
    from ompl import geometric as og

    seed_ompl(seed)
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
    path = setup.getSolutionPath()

    def as_array(p) -> FloatArray:
        out = np.array([[p.getState(k)[i] for i in range(d)] for k in range(p.getStateCount())])
        out[0], out[-1] = a, b
        return out

    raw = as_array(path)
    if params.simplify:
        return shortcut(raw, is_free, step=params.edge_step / 2), raw
    return raw, raw


def shortcut(path: npt.ArrayLike, is_free: Validity, *, step: float) -> FloatArray:
    """Greedy shortcutting: from each kept waypoint, jump to the farthest later waypoint
    that a free straight edge reaches. Deterministic, and cheap on the few dozen waypoints
    of an RRTConnect path (a blocked edge fails at its first colliding check)."""
    P = np.asarray(path, dtype=np.float64)
    kept = [0]
    i = 0
    while i < len(P) - 1:
        j = len(P) - 1
        while j > i + 1 and not edge_is_free(P[i], P[j], is_free, step=step):
            j -= 1
        kept.append(j)
        i = j
    return P[kept]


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


def densify(q: npt.ArrayLike, *, step: float) -> tuple[FloatArray, npt.NDArray[np.int64]]:
    """The samples of a trajectory with points added between any two that are more than
    `step` apart in some joint, and repeated samples dropped.

    Returns:
        The dense configurations (m, d) and, for each, the index of the sample whose
        outgoing edge it lies on.
    """
    Q = np.asarray(q, dtype=np.float64)
    if len(Q) < 2:
        return Q.copy(), np.zeros(len(Q), dtype=np.int64)
    D = np.diff(Q, axis=0)
    gaps = np.max(np.abs(D), axis=1)
    # Each edge in n equal parts (none for a repeated sample): its j-th point is
    # Q[k] + D[k] * (j / n), j = 1..n.
    parts = np.where(gaps == 0.0, 0, np.maximum(1, np.ceil(gaps / step))).astype(np.int64)
    owners = np.repeat(np.arange(len(D)), parts)
    first = np.cumsum(parts) - parts
    j = np.arange(len(owners)) - first[owners] + 1
    points = Q[owners] + D[owners] * (j / parts[owners])[:, None]
    return np.vstack([Q[:1], points]), np.concatenate([[0], owners]).astype(np.int64)


def first_collision_batch(
    q: npt.ArrayLike,
    are_free: Callable[[FloatArray], npt.NDArray[np.bool_]],
    *,
    step: float = 0.01,
    corners: npt.ArrayLike | None = None,
) -> int | None:
    """`first_collision` with one batched validity call (e.g. the checker's parallel
    CheckConfigsCollisionFree) over the densified samples.

    Args:
        q: the samples, shape (k, d).
        are_free: validity of configurations (m, d) at once.
        step: largest joint step between checked configurations.
        corners: indices of the samples where the motion may turn (a path's waypoints).
            When given, the motion is taken to be straight between them (as ruckig's
            phase-synchronised edges are), and only the samples needed to keep the checked
            ones at most `step` apart are checked (each the last within `step` of the one
            before): the same motion, checked with fewer configurations.
    """
    Q = np.asarray(q, dtype=np.float64)
    index = np.arange(len(Q))
    if corners is not None:
        turn = np.zeros(len(Q), dtype=bool)
        turn[np.asarray(corners, dtype=np.int64)] = True
        turn[[0, -1]] = True
        index = np.array(_thinned(Q, turn, step))
    points, owners = densify(Q[index], step=step)
    free = np.asarray(are_free(points), dtype=bool)
    bad = np.flatnonzero(~free)
    return None if len(bad) == 0 else int(index[owners[bad[0]]])


def _thinned(Q: FloatArray, turn: npt.NDArray[np.bool_], step: float) -> list[int]:
    """The samples of Q to check (see `first_collision_batch`): the turns (first and last
    included), and after each kept sample the last one within `step` of it.

    The next sample farther than `step` is usually a few samples on: each sample's distance
    to the next `_AHEAD` is computed for all samples at once, and only a kept sample whose
    next one lies beyond them is followed further.
    """
    n = len(Q)
    turns = np.flatnonzero(turn)
    next_turn = turns[np.minimum(np.searchsorted(turns, np.arange(n), side="right"), len(turns) - 1)]
    # first_far[j]: the first sample k in j + 2 .. j + _AHEAD farther than `step` from j (n: none).
    first_far = np.full(n, n, dtype=np.int64)
    for w in range(_AHEAD, 1, -1):
        far = np.flatnonzero(np.max(np.abs(Q[w:] - Q[:-w]), axis=1) > step)
        first_far[far] = far + w
    kept = [0]
    j = 0
    while j < n - 1:
        t = int(next_turn[j])
        k = int(first_far[j])
        if k > t and t > j + _AHEAD:
            # Not within the first _AHEAD: look on, a window at a time.
            k, start, size = t + 1, j + _AHEAD + 1, 4 * _AHEAD
            while start <= t:
                stop = min(start + size, t + 1)
                far = np.flatnonzero(np.max(np.abs(Q[start:stop] - Q[j]), axis=1) > step)
                if len(far):
                    k = start + int(far[0])
                    break
                start, size = stop, 2 * size
        j = k - 1 if k <= t else t
        kept.append(j)
    return kept


# How many samples ahead `_thinned` looks for the next farther than the step in one pass.
_AHEAD = 8
