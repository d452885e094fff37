"""The parameters of an execution, and the failure of one object at one of its stages."""

import dataclasses

from executor.execution.results import STAGES
from executor.execution.verdicts import VerdictThresholds
from executor.motion.grasping import GraspParams
from executor.motion.params import MotionParams
from executor.motion.placement_rules import PlacementParams
from executor.motion.planning import PlanningError


@dataclasses.dataclass(frozen=True)
class ExecutionParams:
    """Parameters of one execution.

    Attributes:
        max_attempts: grasp attempts per object (a slipped or dropped object is retried
            with a new grasp from a new perception).
        max_relays: how often an object may be set down on the way for the other arm,
            when no single arm reaches both it and the goal's region.
        thresholds: where the verdicts change.
        motion: planning and timing.
        grasp: grasp geometry.
        placement: placement sampling and checks.
        grasp_rounds: how many grasps per arm are tried when the motion of one cannot be
            planned (each round moves on to the next grasp of the arms that failed).
        settle_time: simulated seconds at most for the objects to come to rest, at the
            start and before verifying.
        disturbed_distance: another object that moved more than this (m) was disturbed.
        start_delay: seconds between planning and the start of a motion in simulation.
        held_shrink: how far (m) the held object's planning box is shrunk per face, so that
            it does not touch the support it leaves or lands on (above the checker's padding).
        capture_attempts: how many frames are captured, when the camera loses them, before
            a perception fails.
        make_room: how many bystanders (objects the goal does not select) may be moved out
            of the way of one selected object that finds no free spot in the goal's region,
            or no grasp, because of them (`executor.execution.make_room`); 0 moves only what the
            goal selects. Each is reported (`ExecutionReport.moved_aside`).
    """

    max_attempts: int = 3
    max_relays: int = 1
    thresholds: VerdictThresholds = VerdictThresholds()
    motion: MotionParams = MotionParams()
    grasp: GraspParams = GraspParams()
    placement: PlacementParams = PlacementParams()
    grasp_rounds: int = 3
    settle_time: float = 1.5
    disturbed_distance: float = 0.01
    start_delay: float = 0.05
    held_shrink: float = 0.007
    capture_attempts: int = 3
    make_room: int = 2

    def __post_init__(self) -> None:
        if self.max_attempts < 1:
            raise ValueError(f"max_attempts={self.max_attempts!r} must be >= 1")
        if self.make_room < 0:
            raise ValueError(f"make_room={self.make_room!r} must be >= 0 (0: never move a bystander)")
        if self.capture_attempts < 1:
            raise ValueError(f"capture_attempts={self.capture_attempts!r} must be >= 1")
        if self.held_shrink <= self.motion.padding:
            raise ValueError(
                f"held_shrink={self.held_shrink!r} must exceed the checker's padding {self.motion.padding!r}, "
                "or the held object collides with the support it is lifted from"
            )


class ExecutionFailure(Exception):
    """One object's failure at a stage; caught per object and turned into its result."""

    def __init__(self, stage: str, reason: str) -> None:
        if stage not in STAGES:
            raise ValueError(f"unknown stage {stage!r}; stages: {', '.join(STAGES)}")
        self.stage = stage
        self.reason = reason
        super().__init__(f"{stage}: {reason}")


def stage_of(error: PlanningError) -> str:
    """The report's stage for a planning error's stage ("ik:pregrasp" -> "ik", ...)."""
    head = error.stage.split(":", 1)[0]
    return {"ik": "ik", "place": "place", "path": "path", "timing": "path", "check": "path"}.get(head, "path")
