"""Path planning (OMPL RRTConnect) and ruckig timing on toy joint spaces."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from executor.motion.planning import (
    PlannerParams,
    PlanningError,
    edge_is_free,
    first_collision,
    first_collision_batch,
    plan_path,
)
from executor.motion.timing import JointLimits, time_path


def wall_with_gap(q: np.ndarray) -> bool:
    """A 2-D joint space with a wall at x in [0.45, 0.55] except for a gap at y in [0.8, 0.95]."""
    x, y = q[0], q[1]
    return not (0.45 <= x <= 0.55 and not 0.8 <= y <= 0.95)


LO, HI = np.zeros(2), np.ones(2)


def test_straight_edge_when_free():
    path = plan_path([0.1, 0.1], [0.3, 0.9], wall_with_gap, LO, HI, seed=0)
    assert path.tolist() == [[0.1, 0.1], [0.3, 0.9]]


def test_rrt_connect_finds_the_gap_and_every_edge_is_free():
    path = plan_path([0.1, 0.1], [0.9, 0.1], wall_with_gap, LO, HI, seed=1, params=PlannerParams(edge_step=0.005))
    assert path[0].tolist() == [0.1, 0.1] and path[-1].tolist() == [0.9, 0.1]
    # Every edge is free at half the planner's edge step, per joint (its contract).
    assert all(edge_is_free(a, b, wall_with_gap, step=0.0025) for a, b in zip(path[:-1], path[1:]))
    assert len(path) >= 3


def test_a_path_depends_only_on_its_query_and_seed():
    # OMPL's generator is process-wide: a path must not depend on what the process planned
    # before (a scene evaluated after others, or alone on a worker, plans the same).
    script = (
        "import numpy as np\n"
        "from executor.motion.planning import PlannerParams, plan_path\n"
        "from tests.executor.test_motion_core import wall_with_gap\n"
        "params = PlannerParams(edge_step=0.005)\n"
        "if {before}:\n"
        "    plan_path([0.9, 0.2], [0.2, 0.1], wall_with_gap, np.zeros(2), np.ones(2), seed=3, params=params)\n"
        "path = plan_path([0.1, 0.1], [0.9, 0.1], wall_with_gap, np.zeros(2), np.ones(2), seed=7, params=params)\n"
        "other = plan_path([0.1, 0.1], [0.9, 0.1], wall_with_gap, np.zeros(2), np.ones(2), seed=8, params=params)\n"
        "print(path.round(12).tolist(), len(other) != len(path) or not np.allclose(other, path))\n"
    )
    root = Path(__file__).resolve().parents[2]
    runs = [subprocess.run([sys.executable, "-c", script.format(before=before)], capture_output=True, text=True,
                           cwd=root, check=True).stdout for before in (False, False, True)]
    assert runs[0] == runs[1] == runs[2] and runs[0].startswith("[[0.1, 0.1]")
    # Another seed finds another path (the seed is used at all).
    assert runs[0].strip().endswith("True")


def test_planning_failures_name_the_stage_and_reason():
    with pytest.raises(PlanningError, match="transit: the goal configuration is in collision"):
        plan_path([0.1, 0.1], [0.5, 0.1], wall_with_gap, LO, HI, seed=0, stage="transit")
    with pytest.raises(PlanningError, match=r"outside the joint limits at joints \[1\]"):
        plan_path([0.1, 1.2], [0.2, 0.1], wall_with_gap, LO, HI, seed=0)
    closed = lambda q: not (0.45 <= q[0] <= 0.55)  # noqa: E731 - a wall without a gap
    with pytest.raises(PlanningError, match="no collision-free path within 0.2 s"):
        plan_path([0.1, 0.1], [0.9, 0.1], closed, LO, HI, seed=0, params=PlannerParams(time_limit=0.2))


LIMITS = JointLimits(velocity=[1.0, 2.0, 1.5], acceleration=[3.0, 4.0, 3.0], jerk=[20.0, 30.0, 25.0])


def test_timed_path_respects_velocity_acceleration_and_jerk_limits():
    W = np.array([[0.0, 0.0, 0.0], [1.0, 0.5, -0.3], [1.0, 0.5, -0.3], [0.2, 1.0, 0.0], [0.2, 1.2, 0.4]])
    path = time_path(W, LIMITS, dt=0.002)
    assert np.all(np.abs(path.v) <= LIMITS.velocity + 1e-9)
    assert np.all(np.abs(path.a) <= LIMITS.acceleration + 1e-9)
    assert np.all(np.abs(path.jerk()) <= LIMITS.jerk + 1e-6)
    # Rest to rest at every waypoint, reached exactly.
    for k, t in enumerate(path.waypoint_times):
        i = int(np.argmin(np.abs(path.t - t)))
        assert path.q[i] == pytest.approx(W[k]) and np.allclose(path.v[i], 0.0)
    # Phase synchronisation keeps each segment on its straight, checked edge.
    for k in range(1, len(W)):
        seg = path.q[(path.t >= path.waypoint_times[k - 1]) & (path.t <= path.waypoint_times[k])]
        e = W[k] - W[k - 1]
        if np.linalg.norm(e) == 0:
            continue
        s = (seg - W[k - 1]) @ e / (e @ e)
        assert np.max(np.abs(seg - W[k - 1] - np.outer(s, e))) < 1e-9
        assert np.all(np.diff(s) >= -1e-12)


def test_at_least_one_joint_reaches_a_limit_on_a_long_move():
    path = time_path([[0.0, 0.0, 0.0], [3.0, 0.1, 0.1]], LIMITS)
    assert np.max(np.abs(path.v[:, 0])) == pytest.approx(1.0)


def test_timing_rejects_bad_input():
    with pytest.raises(ValueError, match=r"shape \(n, 3\)"):
        time_path(np.zeros((2, 2)), LIMITS)
    with pytest.raises(ValueError, match="jerk limits must be finite and > 0"):
        JointLimits([1.0], [1.0], [0.0])


def test_dense_check_catches_a_trajectory_made_to_collide():
    path = time_path([[0.1, 0.5, 0.0], [0.9, 0.5, 0.0]], LIMITS)
    k = first_collision(path.q[:, :2], wall_with_gap)
    assert k is not None and 0.40 <= path.q[k, 0] <= 0.55
    safe = time_path([[0.1, 0.5, 0.0], [0.4, 0.5, 0.0]], LIMITS)
    assert first_collision(safe.q[:, :2], wall_with_gap) is None
    # A collision strictly between two samples is still found.
    assert first_collision(np.array([[0.4, 0.5], [0.6, 0.5]]), wall_with_gap) == 0


@settings(max_examples=60, deadline=None)
@given(waypoints=st.lists(st.lists(st.floats(-1.0, 1.0), min_size=3, max_size=3), min_size=2, max_size=5),
       samples=st.integers(2, 300), step=st.sampled_from([0.01, 0.03, 0.1]))
def test_the_thinned_dense_check_covers_the_motion_at_its_step(waypoints, samples, step):
    # Samples along a polyline, unevenly spaced (as a timed path slows into its corners).
    W = np.array(waypoints)
    Q, corners = [W[0]], [0]
    for a, b in zip(W[:-1], W[1:]):
        s = np.sort(np.random.default_rng(samples).uniform(0.0, 1.0, samples))
        Q.extend(a + (b - a) * t for t in [*s, 1.0])
        corners.append(len(Q) - 1)
    Q = np.array(Q)
    checked = []

    def record(points):
        checked.append(np.array(points))
        return np.ones(len(points), dtype=bool)

    assert first_collision_batch(Q, record, step=step, corners=corners) is None
    points = checked[0]
    # Every corner is checked, consecutive checks are at most `step` apart, and each lies on
    # the motion.
    for k in corners:
        assert np.min(np.max(np.abs(points - Q[k]), axis=1)) < 1e-12
    assert np.all(np.max(np.abs(np.diff(points, axis=0)), axis=1) <= step + 1e-12)
    for p in points:
        off = []
        for a, b in zip(W[:-1], W[1:]):
            t = np.clip((p - a) @ (b - a) / max((b - a) @ (b - a), 1e-300), 0.0, 1.0)
            off.append(np.linalg.norm(p - (a + t * (b - a))))
        assert min(off) < 1e-9
