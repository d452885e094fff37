"""Jerk-limited timing of a joint-space path with ruckig.

Each edge of a collision-checked path is timed as its own rest-to-rest ruckig segment
with phase synchronisation: every joint starts and stops together and moves in the same
proportion, so the timed motion stays exactly on the straight, checked edge (time
synchronisation alone strayed 0.06 rad from it). Ruckig's intermediate waypoints would
call a cloud service, which is unreachable offline and never used here.
"""

import dataclasses

import numpy as np
import numpy.typing as npt
from ruckig import InputParameter, Result, Ruckig, Synchronization, Trajectory

FloatArray = npt.NDArray[np.float64]


class TimingError(RuntimeError):
    """Ruckig could not time a segment (invalid input or limits)."""


@dataclasses.dataclass(frozen=True, eq=False)
class JointLimits:
    """Kinematic limits of the joints being timed, each an array of shape (d,)."""

    velocity: FloatArray
    acceleration: FloatArray
    jerk: FloatArray

    def __post_init__(self) -> None:
        for name in ("velocity", "acceleration", "jerk"):
            value = np.asarray(getattr(self, name), dtype=np.float64).reshape(-1)
            if not np.all(np.isfinite(value)) or np.any(value <= 0):
                raise ValueError(f"{name} limits must be finite and > 0, got {value.tolist()}")
            object.__setattr__(self, name, value)
        if not (len(self.velocity) == len(self.acceleration) == len(self.jerk)):
            raise ValueError("velocity, acceleration and jerk limits must have the same length")

    def __len__(self) -> int:
        return len(self.velocity)

    def scaled(self, factor: float) -> "JointLimits":
        """Limits scaled by `factor` (velocity), factor^2 (acceleration), factor^3 (jerk):
        the same motions, `factor` times as fast."""
        return JointLimits(self.velocity * factor, self.acceleration * factor**2, self.jerk * factor**3)

    def shares(self, velocity: float, acceleration: float, jerk: float) -> "JointLimits":
        """Limits with each kind scaled by its own share (e.g. slow but not sluggish:
        a small velocity share with larger acceleration and jerk shares)."""
        for name, share in (("velocity", velocity), ("acceleration", acceleration), ("jerk", jerk)):
            if not 0.0 < share <= 1.0:
                raise ValueError(f"the {name} share {share!r} must be in (0, 1]")
        return JointLimits(self.velocity * velocity, self.acceleration * acceleration, self.jerk * jerk)


@dataclasses.dataclass(frozen=True, eq=False)
class TimedPath:
    """A timed joint trajectory sampled at a fixed step.

    Attributes:
        t: sample times, shape (k,), starting at 0.
        q: positions, shape (k, d).
        v: velocities, shape (k, d).
        a: accelerations, shape (k, d).
        waypoint_times: the time at which each input waypoint is reached, shape (n,).
    """

    t: FloatArray
    q: FloatArray
    v: FloatArray
    a: FloatArray
    waypoint_times: FloatArray

    @property
    def duration(self) -> float:
        return float(self.t[-1])

    def jerk(self) -> FloatArray:
        """Finite-difference jerk of the samples, shape (k - 1, d)."""
        return np.diff(self.a, axis=0) / np.diff(self.t)[:, None]


def time_path(waypoints: npt.ArrayLike, limits: JointLimits, *, dt: float = 0.005) -> TimedPath:
    """Time a piecewise-linear joint path, rest to rest at every waypoint.

    Args:
        waypoints: array of shape (n >= 1, d), the collision-checked path.
        limits: velocity, acceleration and jerk limits of the d joints.
        dt: sampling step of the result (s).

    Returns:
        The timed path, sampled every `dt` and at every waypoint.

    Raises:
        TimingError: ruckig rejected a segment.
    """
    W = np.asarray(waypoints, dtype=np.float64)
    if W.ndim != 2 or W.shape[0] < 1 or W.shape[1] != len(limits):
        raise ValueError(f"waypoints must have shape (n, {len(limits)}), got {W.shape}")
    if not np.all(np.isfinite(W)):
        raise ValueError("waypoints must be finite")
    if not dt > 0:
        raise ValueError(f"dt={dt!r} must be > 0")
    d = W.shape[1]
    otg = Ruckig(d)
    times, qs, vs, accs, marks = [np.array([0.0])], [W[:1]], [np.zeros((1, d))], [np.zeros((1, d))], [0.0]
    clock = 0.0
    for k in range(1, len(W)):
        if np.allclose(W[k], W[k - 1], atol=1e-12):
            marks.append(clock)
            continue
        inp = InputParameter(d)
        inp.current_position = W[k - 1].tolist()
        inp.current_velocity = [0.0] * d
        inp.current_acceleration = [0.0] * d
        inp.target_position = W[k].tolist()
        inp.target_velocity = [0.0] * d
        inp.target_acceleration = [0.0] * d
        inp.max_velocity = limits.velocity.tolist()
        inp.max_acceleration = limits.acceleration.tolist()
        inp.max_jerk = limits.jerk.tolist()
        inp.synchronization = Synchronization.Phase
        segment = Trajectory(d)
        result = otg.calculate(inp, segment)
        if result not in (Result.Working, Result.Finished):
            raise TimingError(f"ruckig could not time edge {k} ({W[k - 1].round(3)} -> {W[k].round(3)}): {result}")
        duration = segment.duration
        local = np.arange(dt, duration, dt)
        local = np.append(local, duration) if (len(local) == 0 or duration - local[-1] > 1e-9) else local
        samples = [segment.at_time(float(s)) for s in local]
        times.append(clock + local)
        qs.append(np.array([s[0] for s in samples]))
        vs.append(np.array([s[1] for s in samples]))
        accs.append(np.array([s[2] for s in samples]))
        qs[-1][-1] = W[k]  # exactly at the waypoint, not a float's width off
        vs[-1][-1] = 0.0
        accs[-1][-1] = 0.0
        clock += duration
        marks.append(clock)
    return TimedPath(
        t=np.concatenate(times),
        q=np.vstack(qs),
        v=np.vstack(vs),
        a=np.vstack(accs),
        waypoint_times=np.array(marks),
    )


def to_piecewise_polynomial(path: TimedPath):
    """The timed path as a Drake cubic Hermite trajectory (positions, with velocities),
    e.g. for a TrajectorySource with output_derivative_order=1 ([q; v])."""
    from pydrake.trajectories import PiecewisePolynomial

    if len(path.t) < 2:
        return PiecewisePolynomial.ZeroOrderHold([0.0, 1e-3], np.column_stack([path.q[0], path.q[0]]))
    return PiecewisePolynomial.CubicHermite(path.t, path.q.T, path.v.T)
