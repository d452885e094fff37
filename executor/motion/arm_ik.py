"""Closed-form inverse kinematics of a 7-joint arm with a spherical shoulder and a
spherical wrist (the humanoid's arms: shoulder pitch, roll and yaw about one point, an
elbow, wrist yaw, pitch and roll about another).

Such an arm reaches a hand pose with a one-parameter family of postures: the elbow swings
on a circle about the line from the shoulder to the wrist (the swivel angle psi). The hand
fixes the wrist centre; the shoulder-to-wrist distance fixes the elbow's angle (Paden-Kahan
subproblem 3); for each psi the shoulder's three angles follow from where the upper arm
points and how it is twisted, and the wrist's three from the rotation left over (each
three-angle decomposition has up to two branches). `SphericalArm.solve` returns every
solution on a grid of psi that lies within the joint limits, each checked by forward
kinematics, so that a caller can pick the one nearest a posture it likes and check the
others against the scene in turn. docs/design.md (the stage "grasp and arm") says how the
executor picks.

The geometry is read from the model at its zero configuration (each joint's axis and a
point on it in W; the forward kinematics is their product of exponentials), so nothing
here knows one robot, only the structure; `SphericalArm.from_plant` returns None for an
arm without it, and the caller keeps its numerical IK.
"""

import dataclasses
import math
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import Frame, Joint
from pydrake.systems.framework import Context

FloatArray = npt.NDArray[np.float64]

# How far (m, and in a rotation matrix's entries) a solution may miss the pose asked for:
# round-off, not a tolerance of the task.
_EXACT = 1e-6

_I = np.eye(3)


@dataclasses.dataclass(frozen=True)
class SphericalArm:
    """A 7-joint revolute arm whose first three axes meet at the shoulder centre and last
    three at the wrist centre, all in W at the zero configuration.

    Attributes:
        axes: (7, 3) unit axes of the joints, shoulder to wrist.
        points: (7, 3) a point on each axis (the joint's origin).
        R_WT0: the tool frame's rotation at the zero configuration.
        p_WT0: the tool frame's origin at the zero configuration.
        p_WS: the shoulder centre.
        p_WC: the wrist centre.
        lower: (7,) lower joint limits (rad).
        upper: (7,) upper joint limits (rad).
    """

    axes: FloatArray
    points: FloatArray
    R_WT0: FloatArray
    p_WT0: FloatArray
    p_WS: FloatArray
    p_WC: FloatArray
    lower: FloatArray
    upper: FloatArray

    def __post_init__(self) -> None:
        # Each axis's cross-product matrix K and K @ K, for Rodrigues' formula.
        K = np.array([_skew(axis) for axis in self.axes])
        object.__setattr__(self, "_K", K)
        object.__setattr__(self, "_KK", K @ K)

    def _rot(self, joint: int, angles: FloatArray) -> FloatArray:
        """Rotations (k, 3, 3) about the joint's axis by each of `angles` (k,)."""
        return _rodrigues(self._K[joint], self._KK[joint], angles)

    @classmethod
    def from_plant(cls, plant: MultibodyPlant, context: Context, joints: Sequence[Joint],
                   tool: Frame) -> "SphericalArm | None":
        """The arm of `joints` (7 revolute joints of `plant`, shoulder to wrist) ending in
        frame `tool`, read at the zero positions of `context`; None when the joints are
        not such an arm (not revolute, not a serial chain, axes that do not meet, or a
        forward kinematics that does not match the plant's)."""
        if len(joints) != 7 or any(j.type_name() != "revolute" for j in joints):
            return None
        if any(joints[i + 1].parent_body().index() != joints[i].child_body().index() for i in range(6)):
            return None
        zero = context.Clone()
        plant.SetPositions(zero, np.zeros(plant.num_positions()))
        axes, points = [], []
        for joint in joints:
            X_WJ = joint.frame_on_child().CalcPoseInWorld(zero)
            axes.append(X_WJ.rotation().matrix() @ np.asarray(joint.revolute_axis(), dtype=np.float64))
            points.append(X_WJ.translation())
        axes, points = np.array(axes), np.array(points)
        p_WS = _meeting_point(axes[:3], points[:3])
        p_WC = _meeting_point(axes[4:], points[4:])
        if p_WS is None or p_WC is None:
            return None
        # The decomposition into three angles needs each middle axis perpendicular to the last,
        # and the elbow must bend: its axis off the line through either centre.
        if abs(axes[1] @ axes[2]) > _EXACT or abs(axes[5] @ axes[6]) > _EXACT:
            return None
        for centre in (p_WS, p_WC):
            offset = centre - points[3]
            if np.linalg.norm(offset - (offset @ axes[3]) * axes[3]) < _EXACT:
                return None
        X_WT0 = tool.CalcPoseInWorld(zero)
        lower = np.array([j.position_lower_limits()[0] for j in joints], dtype=np.float64)
        upper = np.array([j.position_upper_limits()[0] for j in joints], dtype=np.float64)
        arm = cls(axes, points, X_WT0.rotation().matrix(), X_WT0.translation(), p_WS, p_WC, lower, upper)
        # The product of exponentials holds only if nothing but these joints moves the tool
        # (a fixed base): checked against the plant at a few postures.
        rng = np.random.default_rng(0)
        probe = context.Clone()
        positions = np.array([j.position_start() for j in joints])
        for _ in range(4):
            q7 = rng.uniform(np.maximum(lower, -math.pi), np.minimum(upper, math.pi))
            q = np.zeros(plant.num_positions())
            q[positions] = q7
            plant.SetPositions(probe, q)
            X = tool.CalcPoseInWorld(probe)
            R, p = arm.forward(q7[None, :])
            if np.abs(R[0] - X.rotation().matrix()).max() > _EXACT or np.abs(p[0] - X.translation()).max() > _EXACT:
                return None
        return arm

    def forward(self, Q: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
        """The tool's rotations (k, 3, 3) and origins (k, 3) in W at joint angles Q (k, 7)."""
        Q = np.atleast_2d(np.asarray(Q, dtype=np.float64))
        R = np.broadcast_to(self.R_WT0, (len(Q), 3, 3)).copy()
        p = np.broadcast_to(self.p_WT0, (len(Q), 3)).copy()
        for i in range(6, -1, -1):
            Ri = self._rot(i, Q[:, i])
            p = self.points[i] + np.einsum("kij,kj->ki", Ri, p - self.points[i])
            R = Ri @ R
        return R, p

    def solve(self, R_WT: npt.ArrayLike, p_WT: npt.ArrayLike, *, swivels: int,
              references: npt.ArrayLike = ()) -> FloatArray:
        """Every solution (k, 7) that puts the tool at origin `p_WT` and at rotation `R_WT`
        (one (3, 3), or several (f, 3, 3) that leave the wrist centre where it is, such as a
        grasp and the same grasp turned about the tool's axis), with the swivel angle on a
        grid of `swivels` values and at each of `references`' swivels (postures (r, 7) whose
        nearest solutions a caller will want), within the joint limits; (0, 7) when the pose
        is out of reach or every solution breaks a limit."""
        rotations = np.asarray(R_WT, dtype=np.float64).reshape(-1, 3, 3)
        p_WT = np.asarray(p_WT, dtype=np.float64)
        references = np.asarray(references, dtype=np.float64).reshape(-1, 7)
        S, C, E = self.p_WS, self.p_WC, self.points[3]
        # The wrist centre is fixed in the tool frame.
        goals = p_WT + rotations @ (self.R_WT0.T @ (C - self.p_WT0))
        if np.abs(goals - goals[0]).max() > _EXACT:
            return np.vstack([self.solve(R, p_WT, swivels=swivels, references=references) for R in rotations])
        C_goal = goals[0]
        d = float(np.linalg.norm(C_goal - S))
        n = (C_goal - S) / d
        grid = np.linspace(-math.pi, math.pi, swivels, endpoint=False)
        # Where each reference puts the elbow (the shoulder's joints alone move it).
        own = self._shoulders(references) @ (E - S)
        shoulders, elbows = [], []
        for q4 in self._elbow_angles(d):
            C4 = E + self._rot(3, np.array([q4]))[0] @ (C - E)
            R_align = _aligning(C4 - S, C_goal - S)
            # A reference's swivel: the angle about n from the aligned elbow to its own elbow.
            elbow = R_align @ (E - S)
            psi = np.concatenate([grid, _angle_about(n, np.broadcast_to(elbow, own.shape), own)])
            shoulders.append(_rotations(n, psi) @ R_align)
            elbows.append(np.full(len(psi), q4))
        if not shoulders:
            return np.zeros((0, 7))
        R_shoulder = np.concatenate(shoulders)
        Q4 = np.column_stack([self._three_angles(R_shoulder, 0), np.tile(np.concatenate(elbows), 2)])
        Q4 = Q4[self._inside(Q4, slice(0, 4))]
        R_elbow = self._shoulders(Q4) @ self._rot(3, Q4[:, 3])
        # What the wrist must turn, for each target rotation after each arm posture.
        R_wrist = np.swapaxes(R_elbow, 1, 2)[None] @ (rotations @ self.R_WT0.T)[:, None]
        Q567 = self._three_angles(R_wrist.reshape(-1, 3, 3), 4)
        Q = np.column_stack([np.tile(Q4, (2 * len(rotations), 1)), Q567])
        target = np.tile(np.repeat(np.arange(len(rotations)), len(Q4)), 2)
        inside = self._inside(Q, slice(4, 7))
        Q, target = Q[inside], target[inside]
        R, p = self.forward(Q)
        exact = (np.abs(R - rotations[target]).max(axis=(1, 2)) < _EXACT) & (np.abs(p - p_WT).max(axis=1) < _EXACT)
        return Q[exact]

    def _three_angles(self, R: FloatArray, first: int) -> FloatArray:
        """The angles (2k, 3) of joints first, first + 1 and first + 2 (axes a, b, c) with
        Rot(a, alpha) Rot(b, beta) Rot(c, gamma) = R for each of the rotations R (k, 3, 3),
        the k of one branch then the k of the other (b is perpendicular to c). Rows without
        a solution (or at a singularity, where the two outer angles are one) come out wrong
        and are dropped by the forward-kinematics check.

        a' R c = a' Rot(b, beta) c = (a.c) cos(beta) + (a.(b x c)) sin(beta) gives beta (two
        branches); alpha turns Rot(b, beta) c onto R c about a; gamma is what is left, about c.
        """
        a, b, c = self.axes[first : first + 3]
        lam, mu = float(a @ c), float(a @ np.cross(b, c))
        k = np.einsum("i,kij,j->k", a, R, c) / math.hypot(lam, mu)
        spread = np.arccos(np.clip(k, -1.0, 1.0))
        phi = math.atan2(mu, lam)
        beta = np.concatenate([phi + spread, phi - spread])
        R = np.concatenate([R, R])
        R_b = self._rot(first + 1, beta)
        alpha = _angle_about(a, R_b @ c, R @ c)
        turned = (np.swapaxes(self._rot(first, alpha) @ R_b, 1, 2) @ R) @ b
        gamma = np.arctan2((turned @ self._K[first + 2]) @ b, turned @ b)
        return np.column_stack([alpha, beta, gamma])

    def _elbow_angles(self, d: float) -> list[float]:
        """The elbow angles (within limits) that put the wrist centre `d` from the shoulder."""
        a4, E = self.axes[3], self.points[3]
        u, v = self.p_WC - E, self.p_WS - E
        u_perp, v_perp = u - (u @ a4) * a4, v - (v @ a4) * a4
        nu, nv = float(np.linalg.norm(u_perp)), float(np.linalg.norm(v_perp))
        offset = float(a4 @ (u - v))
        cosine = (nu**2 + nv**2 + offset**2 - d**2) / (2.0 * nu * nv)
        if abs(cosine) > 1.0 + _EXACT:
            return []
        theta0 = _angle_about(a4, u[None], v[None])[0]
        spread = math.acos(min(1.0, max(-1.0, cosine)))
        Q = np.zeros((2, 7))
        Q[:, 3] = theta0 - spread, theta0 + spread
        angles: list[float] = []
        for q4 in Q[self._inside(Q, slice(3, 4)), 3]:
            if all(abs(q4 - other) > _EXACT for other in angles):
                angles.append(float(q4))
        return angles

    def _shoulders(self, Q: FloatArray) -> FloatArray:
        """The shoulder's rotations (k, 3, 3) at the joint angles of Q's rows (its first three)."""
        return self._rot(0, Q[:, 0]) @ self._rot(1, Q[:, 1]) @ self._rot(2, Q[:, 2])

    def _inside(self, Q: FloatArray, joints: slice) -> npt.NDArray[np.bool_]:
        """Which rows of Q have the angles of `joints` within limits, shifting those angles
        (in place) by a turn where that helps and clipping round-off at the limits."""
        lower, upper = self.lower[joints], self.upper[joints]
        A = (Q[:, joints] + math.pi) % (2 * math.pi) - math.pi
        A = np.where(A < lower - _EXACT, A + 2 * math.pi, A)
        A = np.where(A > upper + _EXACT, A - 2 * math.pi, A)
        inside = np.all((A >= lower - _EXACT) & (A <= upper + _EXACT), axis=1)
        Q[:, joints] = np.clip(A, lower, upper)
        return inside


def _skew(v: FloatArray) -> FloatArray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _rotations(axis: FloatArray, angles: FloatArray) -> FloatArray:
    """Rotations (k, 3, 3) about a unit `axis` by each of `angles` (k,)."""
    K = _skew(axis)
    return _rodrigues(K, K @ K, angles)


def _rodrigues(K: FloatArray, KK: FloatArray, angles: FloatArray) -> FloatArray:
    """Rodrigues' formula for the axis whose cross-product matrix is K (KK = K @ K)."""
    s, c = np.sin(angles)[:, None, None], np.cos(angles)[:, None, None]
    return _I + s * K + (1.0 - c) * KK


def _angle_about(axis: FloatArray, u: FloatArray, v: FloatArray) -> FloatArray:
    """The angles (k,) about `axis` that turn each u (k, 3) towards v (k, 3): their parts
    perpendicular to the axis (Paden-Kahan subproblem 1)."""
    u_perp = u - (u @ axis)[:, None] * axis
    v_perp = v - (v @ axis)[:, None] * axis
    # axis . (u x v) = u . (v x axis), and v x axis is v @ skew(axis) row by row.
    return np.arctan2(np.einsum("ki,ki->k", u_perp, v_perp @ _skew(axis)), np.einsum("ki,ki->k", u_perp, v_perp))


def _aligning(x: FloatArray, y: FloatArray) -> FloatArray:
    """A rotation that turns the direction of x onto the direction of y."""
    x, y = x / np.linalg.norm(x), y / np.linalg.norm(y)
    axis = np.cross(x, y)
    s, c = float(np.linalg.norm(axis)), float(x @ y)
    if s < _EXACT:
        if c > 0:
            return np.eye(3)
        # Half a turn about any axis perpendicular to x.
        other = np.eye(3)[int(np.argmin(np.abs(x)))]
        axis = np.cross(x, other)
        return _rotations(axis / np.linalg.norm(axis), np.array([math.pi]))[0]
    return _rotations(axis / s, np.array([math.atan2(s, c)]))[0]


def _meeting_point(axes: FloatArray, points: FloatArray) -> FloatArray | None:
    """The point where the lines (axes, points) meet, or None when they do not."""
    A = np.zeros((3, 3))
    rhs = np.zeros(3)
    for axis, point in zip(axes, points):
        P = np.eye(3) - np.outer(axis, axis)
        A += P
        rhs += P @ point
    p = np.linalg.lstsq(A, rhs, rcond=None)[0]
    for axis, point in zip(axes, points):
        off = (p - point) - ((p - point) @ axis) * axis
        if np.linalg.norm(off) > _EXACT:
            return None
    return p
