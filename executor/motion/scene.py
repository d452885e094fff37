"""The planning scene: the collision scene of a scenario's robot and fixtures
(`executor.motion.collision`) with key-pose IK for either arm.

Key poses are top-down gripper poses (`executor.motion.ik.top_down_pose`) solved by
`PlanningScene.solve_ik` and checked against the perceived objects too. They are solved in
two stages: first without collision constraints from several seeds (about a millisecond
each, and quick to fail when the pose is out of reach), each solution checked against the
whole scene; only when every solution collides is the IK solved again with Drake's
minimum-distance constraint, from the colliding solutions.

A first-stage solve depends only on the arm, the pose and the initial guess of the arm's
joints (no obstacle, fixture or other joint enters it), and the searches ask the same one
again and again (a wide and a narrow grasp share their pre-grasp pose; every placement
tried starts from the same lift): `PlanningScene` remembers the answers.
"""

import math
from collections import OrderedDict

import numpy as np
import numpy.typing as npt
from pydrake.math import RigidTransform, RotationMatrix

from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.solvers import SnoptSolver, SolverOptions

from executor.motion.collision import CollisionScene, SceneState, describe
from executor.motion.ik import BEYOND_REACH, COLLIDES, SELF_COLLISION, UNSOLVED, IkResult
from executor.motion.params import MotionParams
from executor.world.models import FINGER_JOINTS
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
        # First-stage answers (the arm's 7 joints, or None) by (arm, X_WG, initial guess).
        self._first_stage: OrderedDict[tuple[str, bytes, bytes], FloatArray | None] = OrderedDict()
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
            q_seed: the robot's positions (18): the first initial guess, and where the
                rest of the robot stays.
            opening: the fingers' opening (m, both together).
            state: the obstacles and held object the solution must clear.
            restarts: random initial guesses after the fixed ones (default
                `MotionParams.ik_restarts`); 0 for poses near a known solution.
            repair: when every solution collides, solve again with the minimum-distance
                constraint (slow; False when many alternative poses are being screened).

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
        rng = np.random.default_rng(self.seed)
        arm7 = rows[:7]
        seeds = [base[arm7]]
        for posture in (_REACHING_POSTURE, self.home[arm7]):
            seeds.append(np.asarray(posture, dtype=np.float64))
        for _ in range(self.params.ik_restarts if restarts is None else restarts):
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
        futile = contact is not None and contact.body in self._hand[arm] and not contact.itself
        # On the bench's scenes every repair that succeeded did so from the first colliding
        # solution; from the second none did, each failing at the iteration limit (~60 ms).
        for guess in colliding[: self.params.ik_repairs] if repair and not futile else ():
            tried += 1
            q = self._solve(arm, X_WG, base, guess[arm7], min_distance=self.params.ik_min_distance)
            if q is not None and self.is_free(q):
                return IkResult(True, arm, q, "", tried)
        if colliding:
            reason = (f"every configuration of the {arm} arm that reaches the pose collides "
                      f"({describe(contact)})")
            failure = SELF_COLLISION if contact is not None and contact.itself else COLLIDES
        else:
            reason = f"no configuration of the {arm} arm reaches the pose (from {len(seeds)} initial guesses)"
            failure = UNSOLVED
        return IkResult(False, arm, None, reason, tried, failure)

    def _solve(
        self, arm: str, X_WG: RigidTransform, base: FloatArray, guess7: FloatArray, *, min_distance: float | None
    ) -> FloatArray | None:
        """The robot's positions: `base` with the arm's 7 joints solved from `guess7`, or None."""
        rows = self.arm_rows(arm)[:7]
        if min_distance is not None:
            arm7 = self._solve_arm(arm, X_WG, base, guess7, min_distance=min_distance)
        else:
            key = (arm, X_WG.GetAsMatrix4().tobytes(), np.asarray(guess7, dtype=np.float64).tobytes())
            if key in self._first_stage:
                self._first_stage.move_to_end(key)
                arm7 = self._first_stage[key]
            else:
                arm7 = self._solve_arm(arm, X_WG, base, guess7, min_distance=None)
                self._first_stage[key] = arm7
                if len(self._first_stage) > FIRST_STAGE_MEMORY:
                    self._first_stage.popitem(last=False)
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


# How many first-stage answers a scene remembers (a few hundred are asked per object).
FIRST_STAGE_MEMORY = 20_000

# A posture with the hand above the table in front of the shoulder, pointing down (the
# arm's 7 joints, shoulder to wrist): a seed that solves most table-top poses.
_REACHING_POSTURE = (0.9, 0.2, 0.0, 1.3, 0.0, 0.6, 0.0)

