"""The planning scene: the collision scene of a scenario's robot and fixtures
(`executor.motion.collision`) with key-pose IK for either arm.

Key poses are top-down gripper poses (`executor.motion.ik.top_down_pose`) solved by
`PlanningScene.solve_ik` and checked against the perceived objects too. An arm with a
spherical shoulder and wrist (the humanoid's) is solved in closed form
(`executor.motion.arm_ik`): every solution on a grid of the elbow's swivel, of which the
one nearest the robot's posture is checked against the scene first, then the ones nearest
the fixed initial guesses, then others unlike those (`MotionParams.ik_restarts` of them;
all of them where a repair is wanted), the first collision-free one taken.

Otherwise (or with `MotionParams.ik` "numerical") they are solved in two stages: first
without collision constraints from several seeds (some 3 ms each, quick to fail when the
pose is out of reach), each solution checked against the whole scene; only when every
solution collides is the IK solved again with Drake's minimum-distance constraint, from the
colliding solutions.

The solutions of a pose (closed form), or a first-stage solve, depend only on the arm, the
pose and the robot's posture or initial guess (no obstacle, fixture or other joint enters
them), and the searches ask the same one again and again (a wide and a narrow grasp share
their pre-grasp pose; every placement tried starts from the same lift): `PlanningScene`
remembers the answers.
"""

import math
from collections import OrderedDict
from collections.abc import Callable, Iterator

import numpy as np
import numpy.typing as npt
from pydrake.math import RigidTransform, RotationMatrix

from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.solvers import SnoptSolver, SolverOptions

from executor.motion.arm_ik import SphericalArm
from executor.motion.collision import CollisionScene, Contact, SceneState, describe
from executor.motion.ik import BEYOND_REACH, COLLIDES, SELF_COLLISION, UNSOLVED, IkResult
from executor.motion.params import MotionParams
from executor.world.models import ARM_JOINTS, FINGER_JOINTS
from executor.world.scenario import Scenario
from executor.world.tasks import ShelfPose

FloatArray = npt.NDArray[np.float64]


class PlanningScene(CollisionScene):
    """The collision scene (`CollisionScene`) with key-pose IK: top-down gripper poses
    solved for either arm and checked against the perceived objects too.

    Args:
        scenario: the world.
        params: motion parameters (checker padding, IK settings).
        seed: seed of the IK's random restarts (each query restarts it, so an answer does
            not depend on earlier queries).
    """

    def __init__(self, scenario: Scenario, *, params: MotionParams = MotionParams(), seed: int = 0) -> None:
        super().__init__(scenario, params=params)
        self.seed = seed
        # IK runs on the checker's model in the checker's own context (its scene graph gives
        # the minimum-distance constraint the fixtures and the added shapes): each solve sets
        # the positions it starts from, and each check the positions it checks. A context
        # of its own would get every shape added to the checker too (adding and removing
        # one: 1.21 ms with it, 0.87 without).
        self._ik_plant_context = self.checker.model_context().plant_context()
        self._snopt = SnoptSolver()
        # A failing solve should fail fast: these poses are either easy or out of reach. A
        # repair that succeeds does so within some 40 iterations (13 of the bench's 14; one
        # needed more); one that fails runs to the limit (60-180 ms at 80).
        self._snopt_options = {}
        for stage, limit in (("first", 80), ("repair", params.ik_repair_iterations)):
            options = SolverOptions()
            options.SetOption(self._snopt.solver_id(), "Major iterations limit", limit)
            self._snopt_options[stage] = options
        # The bodies whose pose a key pose fixes: the palm (and a held object on it), the fingers.
        self._hand = {arm: frozenset({f"{arm}_palm", *(f"{arm}_{j.removesuffix('_joint')}" for j in FINGER_JOINTS)})
                      for arm in scenario.robot.arms}
        # First-stage answers by (arm, X_WG, initial guess): the arm's 7 joints or None
        # (numerical), every solution (closed form; the guess is the robot's posture).
        self._first_stage: OrderedDict[tuple[str, bytes, bytes], FloatArray | None] = OrderedDict()
        self._closed_form = {arm: self._spherical_arm(arm) if params.ik == "closed_form" else None
                             for arm in scenario.robot.arms}
        self.ready = {arm: self._ready_posture(arm) for arm in scenario.robot.arms}

    # --- Key poses.

    def solve_ik(
        self,
        arm: str,
        X_WG: RigidTransform,
        *,
        shelf: ShelfPose,
        q_seed: npt.ArrayLike,
        opening: float,
        state: SceneState,
        restarts: int | None = None,
        repair: bool = True,
    ) -> IkResult:
        """Robot positions that put `arm`'s gripper frame G at X_WG (top-down, the grasp
        turned by 180 degrees about z_G accepted) and are collision-free in `state`.

        Args:
            arm: the arm.
            X_WG: the gripper pose (`top_down_pose`).
            shelf: the perceived shelf pose.
            q_seed: the robot's positions (18): the posture the answer should be near (the
                first initial guess), and where the rest of the robot stays.
            opening: the fingers' opening (m, both together).
            state: the obstacles and held object the solution must clear.
            restarts: alternatives after the fixed initial guesses (default
                `MotionParams.ik_restarts`): random initial guesses, or closed-form
                solutions unlike those tried; 0 for poses near a known solution.
            repair: when every solution tried collides, try harder (numerical: solve again
                with the minimum-distance constraint; closed form: check every solution
                unlike those tried); False when many alternative poses are being screened.

        Returns:
            The result; `q` has all 18 positions.
        """
        self.set_shelf(shelf)
        self.set_state(state, arm)
        rows = self.arm_rows(arm)
        base = np.asarray(q_seed, dtype=np.float64).copy()
        base[rows[7:]] = 0.5 * opening
        p_wrist = X_WG.translation() - X_WG.rotation().matrix()[:, 2] * self.tool_depth(arm)
        distance = float(np.linalg.norm(p_wrist - self._joint_origin(f"{arm}_shoulder_pitch")))
        if distance > self.reach(arm):
            return IkResult(False, arm, None, f"out of reach: the wrist would be {distance:.3f} m from the {arm} "
                            f"shoulder, the arm reaches {self.reach(arm):.3f} m", 0, BEYOND_REACH)
        restarts = self.params.ik_restarts if restarts is None else restarts
        if self._closed_form[arm] is not None:
            return self._solve_closed_form(arm, X_WG, base, restarts=restarts, repair=repair)
        rng = np.random.default_rng(self.seed)
        arm7 = rows[:7]
        seeds = [base[arm7]]
        for posture in (_REACHING_POSTURE, self.home[arm7]):
            seeds.append(np.asarray(posture, dtype=np.float64))
        for _ in range(restarts):
            seeds.append(rng.uniform(self.lower[arm7], self.upper[arm7]))
        colliding = []
        tried = 0
        for k, guess in enumerate(seeds, start=1):
            tried = k
            q = self._solve(arm, X_WG, base, guess, min_distance=None)
            if q is None:
                continue
            if self.is_free(q):
                return IkResult(True, arm, q, "", k)
            colliding.append(q)
            if len(colliding) >= 2:
                break
        contact = self.nearest_contact(colliding[0]) if colliding else None
        # The hand's pose is the one asked for (to 1 mm and 0.015 rad, some 2.5 mm at the
        # fingertips): a palm, finger or held object that collides with an object or fixture
        # (closer than the checker's padding) keeps about that clearance in any posture,
        # short of the repair's ik_min_distance but for a sliver. Repairing it only spends
        # the slowest solves: none of 60 such repairs on the bench's scenes succeeded.
        futile = self._hand_meets_scene(arm, contact)
        # On the bench's scenes every repair that succeeded did so from the first colliding
        # solution; from the second none did, each failing at the iteration limit (~60 ms).
        for guess in colliding[: self.params.ik_repairs] if repair and not futile else ():
            tried += 1
            q = self._solve(arm, X_WG, base, guess[arm7], min_distance=self.params.ik_min_distance)
            if q is not None and self.is_free(q):
                return IkResult(True, arm, q, "", tried)
        if colliding:
            return _collides(arm, contact, tried)
        reason = f"no configuration of the {arm} arm reaches the pose (from {len(seeds)} initial guesses)"
        return IkResult(False, arm, None, reason, tried, UNSOLVED)

    def _solve_closed_form(self, arm: str, X_WG: RigidTransform, base: FloatArray, *, restarts: int,
                           repair: bool) -> IkResult:
        """`solve_ik` by the arm's closed form: the first collision-free of its solutions in
        the order of `_checking_order`."""
        arm7 = self.arm_rows(arm)[:7]
        references = np.array([base[arm7], _REACHING_POSTURE, self.home[arm7]])
        R_WG, p_WG = X_WG.rotation().matrix(), X_WG.translation()
        kinematics = self._closed_form[arm]
        key = (arm, X_WG.GetAsMatrix4().tobytes(), references[0].tobytes())
        solutions = self._remembered(key, lambda: kinematics.solve(
            np.array([R_WG, R_WG @ _HALF_TURN_Z]), p_WG, swivels=self.params.ik_swivels, references=references))
        if len(solutions) == 0:
            return IkResult(False, arm, None, f"no configuration of the {arm} arm reaches the pose within its "
                            "joint limits", 0, UNSOLVED)
        order = _checking_order(solutions, references, alternatives=len(solutions) if repair else restarts)
        contact = None
        for tried, i in enumerate(order, start=1):
            q = base.copy()
            q[arm7] = solutions[i]
            if self.is_free(q):
                return IkResult(True, arm, q, "", tried)
            if contact is None:
                contact = self.nearest_contact(q)
                if self._hand_meets_scene(arm, contact):
                    break
        return _collides(arm, contact, tried)

    def _hand_meets_scene(self, arm: str, contact: Contact | None) -> bool:
        """Whether the nearest contact is the hand's (or what it holds) with an object or
        fixture: the hand's pose is the one asked for, so it meets it in every posture."""
        return contact is not None and contact.body in self._hand[arm] and not contact.itself

    def _remembered(self, key: tuple[str, bytes, bytes], solve: Callable[[], FloatArray | None]) -> FloatArray | None:
        """The answer to a first-stage query `key`, solved once (the least recently asked forgotten)."""
        if key in self._first_stage:
            self._first_stage.move_to_end(key)
            return self._first_stage[key]
        answer = self._first_stage[key] = solve()
        if len(self._first_stage) > FIRST_STAGE_MEMORY:
            self._first_stage.popitem(last=False)
        return answer

    def _spherical_arm(self, arm: str) -> SphericalArm | None:
        joints = [self.plant.GetJointByName(f"{arm}_{j}", self.models.robot) for j in ARM_JOINTS]
        tool = self.plant.GetFrameByName(f"{arm}_tool", self.models.robot)
        return SphericalArm.from_plant(self.plant, self._zero_context, joints, tool)

    def _solve(
        self, arm: str, X_WG: RigidTransform, base: FloatArray, guess7: FloatArray, *, min_distance: float | None
    ) -> FloatArray | None:
        """The robot's positions: `base` with the arm's 7 joints solved from `guess7`, or None."""
        rows = self.arm_rows(arm)[:7]
        if min_distance is not None:
            arm7 = self._solve_arm(arm, X_WG, base, guess7, min_distance=min_distance)
        else:
            key = (arm, X_WG.GetAsMatrix4().tobytes(), np.asarray(guess7, dtype=np.float64).tobytes())
            arm7 = self._remembered(key, lambda: self._solve_arm(arm, X_WG, base, guess7, min_distance=None))
        if arm7 is None:
            return None
        q = base.copy()
        q[rows] = arm7
        return q

    def _solve_arm(
        self, arm: str, X_WG: RigidTransform, base: FloatArray, guess7: FloatArray, *, min_distance: float | None
    ) -> FloatArray | None:
        """One SNOPT solve of the arm's 7 joints (None when it fails)."""
        rows = self.arm_rows(arm)[:7]
        free = self._q_index[rows]
        q_full = self.full_configuration(base)
        fixed = np.ones(len(q_full), dtype=bool)
        fixed[free] = False
        self.plant.SetPositions(self._ik_plant_context, q_full)
        ik = InverseKinematics(self.plant, self._ik_plant_context, with_joint_limits=True)
        q = ik.q()
        G = self.plant.GetFrameByName(f"{arm}_tool", self.models.robot)
        W = self.plant.world_frame()
        p = X_WG.translation()
        tol = 1e-3
        ik.AddPositionConstraint(G, np.zeros(3), W, p - tol, p + tol)
        R_WG = X_WG.rotation()
        # z_G along the approach; x_G perpendicular to the closing line (y_G along it,
        # either way round: the parallel-jaw hand is symmetric).
        ik.AddAngleBetweenVectorsConstraint(W, R_WG.col(2), G, [0, 0, 1], 0.0, 0.015)
        ik.AddAngleBetweenVectorsConstraint(W, R_WG.col(1), G, [1, 0, 0], math.pi / 2 - 0.015, math.pi / 2 + 0.015)
        if min_distance is not None:
            ik.AddMinimumDistanceLowerBoundConstraint(min_distance, min_distance + 0.03)
        prog = ik.get_mutable_prog()
        prog.AddBoundingBoxConstraint(q_full[fixed], q_full[fixed], q[fixed])
        prog.AddQuadraticErrorCost(0.01 * np.eye(7), guess7, q[free])
        initial = q_full.copy()
        initial[free] = np.clip(guess7, self._full_lower[free], self._full_upper[free])
        options = self._snopt_options["first" if min_distance is None else "repair"]
        result = self._snopt.Solve(prog, initial, options)
        if not result.is_success():
            return None
        return result.GetSolution(q)[free].copy()

    def _ready_posture(self, arm: str) -> FloatArray | None:
        """A posture between home and the table (hand high over the table's near edge,
        pointing down): a via point that spares most approaches and returns a search."""
        side = 1.0 if self.shoulder(arm)[1] > 0 else -1.0
        X = RigidTransform(RotationMatrix.MakeXRotation(math.pi), [0.2, side * 0.24, self.scenario.table.top_z + 0.25])
        self.set_state(SceneState(), arm)
        result = self.solve_ik(arm, X, shelf=ShelfPose.default(self.scenario), q_seed=self.home, opening=0.04,
                               state=SceneState())
        return None if not result.success else result.q[self.arm_rows(arm)]


def _collides(arm: str, contact: Contact | None, tried: int) -> IkResult:
    """The failure of a key pose whose every solution tried collides."""
    reason = f"every configuration of the {arm} arm that reaches the pose collides ({describe(contact)})"
    failure = SELF_COLLISION if contact is not None and contact.itself else COLLIDES
    return IkResult(False, arm, None, reason, tried, failure)


def _checking_order(solutions: FloatArray, references: FloatArray, *, alternatives: int) -> Iterator[int]:
    """The order in which closed-form solutions (k, 7) are checked against the scene, as
    they are needed: the nearest to each of `references` (the robot's posture first), then
    up to `alternatives` more, nearest the first reference first, each unlike every one
    before it (a solution next to one that collides mostly collides too)."""
    order: list[int] = []
    for reference in references:
        i = int(np.argmin(np.linalg.norm(solutions - reference, axis=1)))
        if i not in order:
            order.append(i)
            yield i
    for i in np.argsort(np.linalg.norm(solutions - references[0], axis=1), kind="stable"):
        if alternatives <= 0:
            return
        if np.abs(solutions[order] - solutions[i]).max(axis=1).min() > _UNLIKE:
            order.append(int(i))
            alternatives -= 1
            yield int(i)


# How far apart (rad, in some joint) two closed-form solutions must be to be tried both.
_UNLIKE = 0.5

# The gripper is symmetric: a grasp turned half a turn about z_G is the same grasp.
_HALF_TURN_Z = np.diag([-1.0, -1.0, 1.0])

# How many first-stage answers a scene remembers (a few hundred are asked per object).
FIRST_STAGE_MEMORY = 20_000

# A posture with the hand above the table in front of the shoulder, pointing down (the
# arm's 7 joints, shoulder to wrist): a seed that solves most table-top poses.
_REACHING_POSTURE = (0.9, 0.2, 0.0, 1.3, 0.0, 0.6, 0.0)

