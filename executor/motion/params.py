"""The parameters of motion: the collision checker's padding, key-pose IK, timing."""

import dataclasses

from executor.motion.planning import PlannerParams

# How key poses may be solved (`MotionParams.ik`).
IK_METHODS = ("closed_form", "numerical")


@dataclasses.dataclass(frozen=True)
class MotionParams:
    """Parameters of motion planning and timing.

    Attributes:
        planner: the path planner's parameters (RRTConnect time, simplification, edge step).
        padding: extra distance (m) the checker keeps between the robot (and the held
            object) and everything else; below the IK's minimum distance so that IK
            solutions pass it.
        ik: how key poses are solved: "closed_form" (every solution of an arm with a
            spherical shoulder and wrist, `executor.motion.arm_ik`; an arm without them
            falls back to the numerical IK) or "numerical" (Drake's InverseKinematics with
            SNOPT from several initial guesses).
        ik_swivels: how many swivel angles of the elbow the closed form samples.
        ik_min_distance: minimum distance (m) of the numerical IK's repaired key poses
            from the fixtures.
        ik_restarts: alternatives tried after the fixed initial guesses (numerical: random
            restarts; closed form: solutions unlike those tried).
        ik_repairs: how many of a key pose's colliding solutions (the first found first) the
            numerical IK solves again with the minimum-distance constraint.
        ik_repair_iterations: SNOPT's major iteration limit of such a repair.
        jerk_per_acceleration: each joint's jerk limit is this times its acceleration
            limit (1/s); the model declares velocity and acceleration limits only.
        transit_speed: share of the model's limits used for free-space moves (velocity;
            acceleration by its square, jerk by its cube).
        contact_speed: share used near contact (descend, lift, lower, retreat).
        finger_speed: share of the fingers' limits when they open or close.
        dense_step: joint step (rad or m) of the dense re-check of timed trajectories.
        replans: how often a planned move is planned again when its timed path fails the
            dense re-check.
        sample_dt: sampling step of the timed trajectory (s).
        straight_tolerance: how far (m) the gripper may stray from the straight line of an
            approach or retreat before the edge is split by an IK midpoint.
        stray_tolerance: how far (m) the gripper may stray from the straight line down to
            a grasp before it must clear the object grasped there (see
            `moves.strays_into`): the fingers close around it only at the line's end.
    """

    planner: PlannerParams = PlannerParams(time_limit=1.0, edge_step=0.02, range=0.5)
    padding: float = 0.003
    ik: str = "closed_form"
    ik_swivels: int = 36
    ik_min_distance: float = 0.005
    ik_restarts: int = 6
    ik_repairs: int = 1
    ik_repair_iterations: int = 40
    jerk_per_acceleration: float = 10.0
    transit_speed: float = 0.8
    contact_speed: float = 0.25
    finger_speed: float = 0.5
    dense_step: float = 0.01
    replans: int = 2
    sample_dt: float = 0.005
    straight_tolerance: float = 0.004
    stray_tolerance: float = 0.02

    def __post_init__(self) -> None:
        for name in ("transit_speed", "contact_speed", "finger_speed"):
            value = getattr(self, name)
            if not 0.0 < value <= 1.0:
                raise ValueError(f"{name}={value!r} must be in (0, 1] (a share of the model's limits)")
        if self.ik not in IK_METHODS:
            raise ValueError(f"ik={self.ik!r} must be one of {IK_METHODS}")
        if self.ik_swivels < 1:
            raise ValueError(f"ik_swivels={self.ik_swivels!r} must be >= 1")
        if self.ik_repair_iterations < 1:
            raise ValueError(f"ik_repair_iterations={self.ik_repair_iterations!r} must be >= 1")
        if self.ik_restarts < 0 or self.ik_repairs < 0:
            raise ValueError(f"ik_restarts={self.ik_restarts!r} and ik_repairs={self.ik_repairs!r} must be >= 0")
        if not 0.0 <= self.padding < self.ik_min_distance:
            raise ValueError(
                f"padding={self.padding!r} must be >= 0 and below ik_min_distance={self.ik_min_distance!r}, "
                "or IK solutions would fail the collision check"
            )
