"""What an execution reports: for every object of the task's true work and every object
the goal selected, its stage, reason, attempts and two verdicts; the disturbed objects;
where the time went; and the whole-task figures (docs/design.md, "Measures"). Every type
has `to_json`, the format of `report.json` (`grounded execute`)."""

import dataclasses
import math
from collections.abc import Sequence
from typing import Any

from executor.execution.room import Room
from executor.execution.verdicts import SUCCESSES

# The stages an object can end in, and what each means.
STAGES = {
    "done": "moved and verified: both verdicts are clearly or barely",
    "perceive": "perception lost sight of the object",
    "grasp": "no grasp fits the object, or every grasp slipped or dropped it",
    "place": "no placement inside the goal's region is free, supported and reachable",
    "ik": "no arm reaches the grasp",
    "path": "no collision-free, timed path for the arm",
    "verify": "moved, but the end state does not satisfy the goal (learned or true)",
    "not_selected": "the true task wants it moved, but the learned goal did not select it (the reason says why)",
}


@dataclasses.dataclass(frozen=True)
class ObjectResult:
    """What became of one object of the task: one the goal selected, or one the task's true
    predicate wants moved (its true work), or both.

    Attributes:
        id: the belief's id in the first perception ("" when perception did not see it).
        truth: the simulator's name of the object (ground truth, for people and grading).
        stage: "done", or the stage that failed (see `STAGES`).
        reason: why it failed, for people (empty when done).
        attempts: pick-and-places started (a relay and a retry after a slip each count).
        relays: how often it was set down on the way for the other arm.
        verdict_learned: against the learned goal: clearly, barely, almost or failed.
        verdict_true: against the task's true predicate.
        margin: r = max over hE's models and components of |v'_i| / tau_i at the end
            (None when the object was lost).
        signed_distance_m: d of its footprint centre to the true region's boundary at the
            end (positive inside; None when it does not rest on the region's surface).
        arm: the arm that moved it (None when none did).
        target: (x, y, z) of the chosen placement (footprint centre on its support), or None.
        support: "table" or "shelf": where it was to be placed.
        planning_s: seconds spent planning each attempt (IK, placement, paths, timing, checks).
        room_in_true_region: for a "place" failure, whether the true target region had a
            spot for the object at all (ground truth; False: the scene was full), else None.
        selected: whether the learned goal selected it (hC holds, hE not yet).
        wanted: whether the task's true predicate wants it moved at the start (it
            qualifies, lies at the source and is not yet in the target); None when no
            simulated object answers to the belief.
        rejected_by: for true work the goal did not select because hC rejected it, the
            percepts of the terms that did.
    """

    id: str
    truth: str | None
    stage: str
    reason: str
    attempts: int
    relays: int
    verdict_learned: str
    verdict_true: str
    margin: float | None
    signed_distance_m: float | None
    arm: str | None = None
    target: tuple[float, float, float] | None = None
    support: str | None = None
    planning_s: tuple[float, ...] = ()
    room_in_true_region: bool | None = None
    selected: bool = True
    wanted: bool | None = None
    rejected_by: tuple[str, ...] = ()

    @property
    def succeeded(self) -> bool:
        return self.stage == "done"

    @property
    def moved(self) -> bool:
        """The robot picked it up as work (a pick-and-place of it started)."""
        return self.attempts > 0

    @property
    def completed(self) -> bool:
        """True work that ends in the true target: its true verdict is clearly or barely."""
        return bool(self.wanted) and self.verdict_true in SUCCESSES

    @property
    def wrong_move(self) -> bool:
        """Moved as work, though the true task does not want it moved (a criteria false positive)."""
        return self.moved and not self.wanted

    def to_json(self) -> dict[str, Any]:
        out = dataclasses.asdict(self)
        out["moved"] = self.moved
        out["target"] = None if self.target is None else [round(v, 5) for v in self.target]
        out["planning_s"] = [round(v, 4) for v in self.planning_s]
        for key in ("margin", "signed_distance_m"):
            value = out[key]
            out[key] = None if value is None or not math.isfinite(value) else round(value, 5)
        return out


@dataclasses.dataclass(frozen=True)
class Disturbance:
    """Another object that moved: its name and how far (m, footprint centre)."""

    name: str
    moved_m: float

    def to_json(self) -> dict[str, Any]:
        return {"name": self.name, "moved_m": round(self.moved_m, 4)}


@dataclasses.dataclass(frozen=True)
class MovedAside:
    """A bystander (an object the goal does not select) that the robot moved out of the way.

    Attributes:
        id: the belief's id in the first perception.
        truth: the simulator's name of the object (ground truth, for people).
        for_id: the selected object it was in the way of.
        blocked: what it kept that object from: "place" (a free spot in the goal's region)
            or "ik" (a grasp the fingers get down to).
        stage: "done" when it was put down out of the way, "grasp" when it slipped.
        reason: why moving it failed (empty when done).
        arm: the arm that moved it.
        target: (x, y, z) of the spot it was put down at.
        planning_s: seconds spent planning the move.
    """

    id: str
    truth: str | None
    for_id: str
    blocked: str
    stage: str
    reason: str
    arm: str
    target: tuple[float, float, float]
    planning_s: float = 0.0

    def to_json(self) -> dict[str, Any]:
        out = dataclasses.asdict(self)
        out["target"] = [round(v, 5) for v in self.target]
        out["planning_s"] = round(self.planning_s, 4)
        return out


@dataclasses.dataclass(frozen=True)
class ExecutionTiming:
    """Where the time went.

    Attributes:
        planning_s: total seconds of planning (every attempt of every object).
        simulated_s: seconds of simulated time.
        simulation_wall_s: wall seconds spent simulating them.
        wall_s: wall seconds of the whole execution (perception, planning, simulation).
    """

    planning_s: float
    simulated_s: float
    simulation_wall_s: float
    wall_s: float

    @property
    def realtime_factor(self) -> float:
        """Simulated seconds per wall second of simulation (above 1: faster than real time)."""
        return self.simulated_s / self.simulation_wall_s if self.simulation_wall_s > 0 else math.inf

    def to_json(self) -> dict[str, Any]:
        return {
            "planning_s": round(self.planning_s, 4),
            "simulated_s": round(self.simulated_s, 3),
            "simulation_wall_s": round(self.simulation_wall_s, 3),
            "wall_s": round(self.wall_s, 3),
            "realtime_factor": round(self.realtime_factor, 3),
        }


@dataclasses.dataclass(frozen=True)
class Skipped:
    """A perceived belief that was not part of the work, and why."""

    id: str
    truth: str | None
    reason: str

    def to_json(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def task_figures(objects: Sequence[ObjectResult]) -> dict[str, Any]:
    """The whole-task figures of a scene's objects, or of many scenes' together.

    - true_work: objects the task's true predicate wants moved; completed_true: those whose
      true verdict ends clearly or barely; completion_true: their share (the headline; None
      when there was no true work: that is neither a success nor a failure);
    - missed: true work the learned goal did not select;
    - selected, success_rate_selected: the objects the goal selected, and the share of them
      whose true verdict is clearly or barely (what the robot did with what it chose);
    - moved_as_work, wrong_moves, wrong_move_rate: the objects picked up as work, those of
      them the true task did not want moved, and their share (objects moved out of the way
      on purpose are `moved_aside`, counted apart).
    """
    work = [o for o in objects if o.wanted]
    selected = [o for o in objects if o.selected]
    moved = [o for o in objects if o.moved]
    completed = sum(o.completed for o in work)
    wrong = sum(o.wrong_move for o in moved)
    return {
        "true_work": len(work),
        "completed_true": completed,
        "completion_true": _ratio(completed, len(work)),
        "missed": sum(not o.selected for o in work),
        "selected": len(selected),
        "success_rate_selected": _ratio(sum(o.verdict_true in SUCCESSES for o in selected), len(selected)),
        "moved_as_work": len(moved),
        "wrong_moves": wrong,
        "wrong_move_rate": _ratio(wrong, len(moved)),
    }


def _ratio(a: int, b: int) -> float | None:
    return round(a / b, 4) if b else None


@dataclasses.dataclass(frozen=True)
class ExecutionReport:
    """The outcome of one execution.

    Attributes:
        task: the task's name.
        seed: the seed every random choice came from.
        time_step: the plant's time step (s).
        objects: the selected objects, in the order they were handled, then the task's
            true work that the goal did not select (stage "not_selected").
        skipped: the other perceived beliefs and why they were not selected.
        disturbed: other objects that moved more than the threshold.
        bystanders: how many objects the robot did not set out to move (the disturbed
            ones are among them; those it moved out of the way are not).
        issues: what perception reported.
        timing: where the time went.
        failure: why the execution could not start at all (e.g. "perceive: the camera lost
            every frame ..."), None when it ran.
        room: how many of the selected objects fit, put down in thought at the start, in
            the learned and in the true region (`executor.execution.room`); None when it did not run
            or the shelf was not seen.
        redrawn: how many layouts the seed drew before this scene's and set aside, their
            true region having no room for all their work (`executor.experiments.evaluation.scene_layout`).
        moved_aside: the bystanders moved out of a selected object's way, in order.
    """

    task: str
    seed: int
    time_step: float
    objects: tuple[ObjectResult, ...]
    skipped: tuple[Skipped, ...]
    disturbed: tuple[Disturbance, ...]
    bystanders: int
    issues: tuple[str, ...]
    timing: ExecutionTiming
    failure: str | None = None
    room: Room | None = None
    redrawn: int = 0
    moved_aside: tuple[MovedAside, ...] = ()

    @property
    def succeeded(self) -> bool:
        """It ran, every object of the true work and of the selection is done (none missed),
        and nothing the task did not want was moved as work. A scene without true work and
        without a selection has nothing to fail."""
        return (self.failure is None and all(o.succeeded for o in self.objects)
                and not any(o.wrong_move for o in self.objects))

    @property
    def figures(self) -> dict[str, Any]:
        """The whole-task figures of this scene (`task_figures`)."""
        return task_figures(self.objects)

    def to_json(self) -> dict[str, Any]:
        return {
            "task": self.task,
            "seed": self.seed,
            "time_step": self.time_step,
            "succeeded": self.succeeded,
            "failure": self.failure,
            **self.figures,
            "objects": [o.to_json() for o in self.objects],
            "skipped": [s.to_json() for s in self.skipped],
            "disturbed": [d.to_json() for d in self.disturbed],
            "moved_aside": [m.to_json() for m in self.moved_aside],
            "bystanders": self.bystanders,
            "issues": list(self.issues),
            "timing": self.timing.to_json(),
            "room": None if self.room is None else self.room.to_json(),
            "redrawn": self.redrawn,
            "stages": STAGES,
        }
