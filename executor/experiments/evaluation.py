"""Executions on seeded scenes: one with its replay and report, or many for figures.

`run_scene` is the one call behind `grounded execute` and `grounded demo`: build the world
(with Meshcat when a replay is wanted), lay out the scene of the seed as the scenario draws
it, carry out the goal, and write `replay.html` and `report.json`. `evaluate_task` runs the
same on N scenes (seeds seed, seed + 1, ...) and summarises them (`grounded evaluate`,
`evaluation.json`).

A scene is the first random layout of its seed, as the scenario draws it: never chosen
with the executor's own rules. `scenes_with_room=True` opts into the old filter (the first
of the seed's layouts whose true region holds all the task's work, put down in thought
with the executor's rules; the layouts set aside are counted as `redrawn`), and the
evaluation says so in `scenes`.

The figures are over the whole task (docs/design.md, "Measures"):

- true_work, completion_true: the objects the task's true predicate wants moved, and the
  share of them whose true verdict ends clearly or barely, whether the learned goal
  selected them or not (the headline);
- missed: true work the goal did not select (each is reported as "not_selected", with the
  criterion that rejected it);
- wrong_moves, wrong_move_rate: objects moved as work that the true task did not want
  (criteria false positives), over the objects moved as work;
- success_rate_selected: the share of the selected objects whose true verdict is clearly
  or barely (what the robot did with what it chose);
- disturbed_rate: share of the bystanders (objects the robot did not set out to move) that
  moved more than 1 cm;
- moved_aside: objects the goal does not select that the robot moved on purpose, out of a
  selected object's way (`ExecutionParams.make_room`); they are not bystanders;
- false_clearly: objects graded clearly against the learned goal while the true verdict is
  almost or failed (the learned goal accepting what the task does not);
- planning_s_median: median planning time of one pick-and-place (IK, placement, paths,
  timing and checks; a relay, a retry and a move out of the way are pick-and-places of
  their own);
- realtime_factor_median: median over scenes of simulated time per wall second spent
  simulating, at the plant's time step;
- room: how many of the selected objects fit, put down in thought at each scene's start, in
  the learned and in the true region (`executor.execution.room`): what bounds the selected objects'
  success when the robot moves nothing the goal does not select (`make_room=0`).
"""

import dataclasses
import os
import statistics
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from executor.execution.params import ExecutionParams
from executor.execution.pipeline import execute_task
from executor.execution.results import ExecutionReport, ObjectResult, task_figures
from executor.execution.room import scene_room
from executor.execution.verdicts import ALMOST, CLEARLY, FAILED, VERDICTS
from executor.motion.placement_rules import PlacementRules
from executor.motion.scene import PlanningScene
from executor.parallel import cached, run_jobs
from executor.world.diagram import build_world
from executor.world.layout import Layout, LayoutError, sample_layout
from executor.world.scenario import Scenario, scenario_from_yaml, scenario_to_yaml
from learning.goal import TaskGoal
from perception.files import write_json_atomic, write_text_atomic

# The time step of executions unless told otherwise (s): 5 ms keeps the eleven-object
# scene faster than real time with hydroelastic contact (2 ms runs at about 0.4x), and the
# friction grasps hold at it (tests/executor/test_world_control.py lifts at 5 ms).
DEFAULT_TIME_STEP = 0.005


# Layouts a seed draws in search of one with room for the task's work before giving up.
SCENE_DRAWS = 50
# How the scenes were chosen, as evaluation.json and report.json say it.
SCENES_AS_DRAWN = "the first layout of each seed, as the scenario draws it"
SCENES_WITH_ROOM = "the first layout of each seed whose true region has room for all the work (--scenes-with-room)"


def scene_layout(
    scenario: Scenario, task: str, seed: int, *, params: ExecutionParams = ExecutionParams(),
    scenes_with_room: bool = False,
) -> tuple[Layout, int]:
    """The layout of the scene of `seed` for `task`, and how many drawn before it were set
    aside: the seed's first random layout, as the scenario draws it. With
    `scenes_with_room` (and no fault filling the target on purpose), the first of the seed's
    layouts whose true region holds all the task's work, put down in thought with the
    executor's rules from the ground truth (`executor.execution.room.scene_room`).

    Raises:
        LayoutError: with `scenes_with_room`, no layout with room in `SCENE_DRAWS` draws.
    """
    rng = np.random.default_rng(seed)
    rules = PlacementRules(scenario, params.placement, params.grasp)
    for redrawn in range(SCENE_DRAWS):
        layout = sample_layout(scenario, rng, task=task)
        if not scenes_with_room or scenario.faults.fill_target:
            return layout, 0
        room = scene_room(rules, layout, task, depth=params.thresholds.clearly_distance)
        if room.true_region == room.objects:
            return layout, redrawn
    raise LayoutError(
        f"none of {SCENE_DRAWS} layouts for {task} (seed {seed}) has room in its target region for all its work; "
        "place fewer objects, enlarge the target, or leave out --scenes-with-room to execute the scenes as drawn"
    )


@dataclasses.dataclass(frozen=True)
class SceneRun:
    """One executed scene: the report and where its files went (None when not written)."""

    report: ExecutionReport
    replay_path: Path | None
    report_path: Path | None


def run_scene(
    scenario: Scenario,
    goal: TaskGoal,
    task: str,
    *,
    seed: int,
    out: str | os.PathLike | None = None,
    params: ExecutionParams = ExecutionParams(),
    time_step: float | None = DEFAULT_TIME_STEP,
    replay: bool = True,
    extra: dict[str, Any] | None = None,
    scenes_with_room: bool = False,
) -> SceneRun:
    """Execute a goal in a new random scene and write its replay and report.

    Args:
        scenario: the world.
        goal: the goal to carry out.
        task: the task's name (its layout and true predicate).
        seed: seeds the layout and every choice of the execution.
        out: folder for replay.html and report.json (None: write nothing).
        params: execution parameters.
        time_step: the plant's time step (s); None keeps the scenario's.
        replay: record the execution in Meshcat and write replay.html.
        extra: keys added to report.json (e.g. where the goal came from).
        scenes_with_room: set aside the seed's layouts whose target has no room for all
            the work (`scene_layout`); by default the first layout is the scene.
    """
    from pydrake.geometry import Meshcat

    from executor.execution.replay import ReplayRecorder

    meshcat = Meshcat() if replay else None
    world = build_world(scenario, meshcat=meshcat, time_step=time_step)
    context = world.create_context()
    layout, redrawn = scene_layout(scenario, task, seed, params=params, scenes_with_room=scenes_with_room)
    world.apply_layout(context, layout)
    recorder = ReplayRecorder(meshcat) if meshcat is not None else None
    report = execute_task(world, context, goal, task, seed=seed, params=params, replay=recorder)
    report = dataclasses.replace(report, redrawn=redrawn)
    replay_path = report_path = None
    if out is not None:
        folder = Path(out)
        if recorder is not None:
            replay_path = write_text_atomic(folder / "replay.html", recorder.finish())
        document = {**report.to_json(), "scenario": scenario.source_path or scenario.name,
                    "scenes": SCENES_WITH_ROOM if scenes_with_room else SCENES_AS_DRAWN, "make_room": params.make_room,
                    **(extra or {})}
        report_path = write_json_atomic(folder / "report.json", document)
    return SceneRun(report, replay_path, report_path)


@dataclasses.dataclass(frozen=True)
class EvaluationReport:
    """The figures of N executed scenes of one task.

    Attributes:
        task: the task.
        seed: the first scene's seed (scene k has seed + k).
        time_step: the plant's time step (s).
        reports: each scene's execution report.
        scenes_with_room: whether the scenes were chosen for room (`scene_layout`).
    """

    task: str
    seed: int
    time_step: float
    reports: tuple[ExecutionReport, ...]
    scenes_with_room: bool = False

    @property
    def objects(self) -> list[ObjectResult]:
        return [o for r in self.reports for o in r.objects]

    @property
    def figures(self) -> dict[str, Any]:
        """The whole-task figures of every scene together (`executor.execution.results.task_figures`)."""
        return task_figures(self.objects)

    @property
    def disturbed_rate(self) -> float:
        bystanders = sum(r.bystanders for r in self.reports)
        return sum(len(r.disturbed) for r in self.reports) / bystanders if bystanders else 0.0

    @property
    def false_clearly(self) -> int:
        return sum(o.verdict_learned == CLEARLY and o.verdict_true in (ALMOST, FAILED) for o in self.objects)

    @property
    def planning_s(self) -> list[float]:
        """Every pick-and-place's planning time, those that moved a bystander aside too."""
        return ([t for o in self.objects for t in o.planning_s]
                + [m.planning_s for r in self.reports for m in r.moved_aside])

    @property
    def succeeded(self) -> bool:
        """Some scene had true work, and every scene succeeded (`ExecutionReport.succeeded`):
        an evaluation in which the task wanted nothing moved measured nothing."""
        return self.figures["true_work"] > 0 and all(r.succeeded for r in self.reports)

    @property
    def room(self) -> dict[str, int]:
        """The scenes' `Room`s summed: how many selected objects fit in thought in the
        learned and the true region, beside how many there were."""
        rooms = [r.room for r in self.reports if r.room is not None]
        return {"objects": sum(m.objects for m in rooms), "learned_region": sum(m.learned_region for m in rooms),
                "true_region": sum(m.true_region for m in rooms)}

    def to_json(self) -> dict[str, Any]:
        objects = self.objects
        counts = {
            "learned": {v: sum(o.verdict_learned == v for o in objects) for v in VERDICTS},
            "true": {v: sum(o.verdict_true == v for o in objects) for v in VERDICTS},
        }
        stages: dict[str, int] = {}
        for o in objects:
            stages[o.stage] = stages.get(o.stage, 0) + 1
        factors = [r.timing.realtime_factor for r in self.reports if r.timing.simulation_wall_s > 0]
        planning = self.planning_s
        return {
            "task": self.task,
            "scenes": len(self.reports),
            "scene_rule": SCENES_WITH_ROOM if self.scenes_with_room else SCENES_AS_DRAWN,
            "seeds": [r.seed for r in self.reports],
            "time_step": self.time_step,
            **self.figures,
            "succeeded": self.succeeded,
            "disturbed_rate": round(self.disturbed_rate, 4),
            "disturbed": sum(len(r.disturbed) for r in self.reports),
            "bystanders": sum(r.bystanders for r in self.reports),
            "moved_aside": sum(len(r.moved_aside) for r in self.reports),
            "false_clearly": self.false_clearly,
            "missed_by": _missed_by(objects),
            "runs_failed": [{"seed": r.seed, "failure": r.failure} for r in self.reports if r.failure is not None],
            "verdict_counts": counts,
            "stage_counts": stages,
            "room": self.room,
            "redrawn": sum(r.redrawn for r in self.reports),
            "pick_and_places": len(planning),
            "planning_s_median": round(statistics.median(planning), 4) if planning else None,
            "planning_s_max": round(max(planning), 4) if planning else None,
            "realtime_factor_median": round(statistics.median(factors), 3) if factors else None,
            "simulated_s": round(sum(r.timing.simulated_s for r in self.reports), 2),
            "wall_s": round(sum(r.timing.wall_s for r in self.reports), 2),
            "reports": [r.to_json() for r in self.reports],
        }


def _missed_by(objects: list[ObjectResult]) -> dict[str, int]:
    """The true work the goal did not select, counted by what kept it out: the percepts of
    the hC terms that rejected it ("hC: height, hue"), or the reason ("already satisfies
    hE", what perception did)."""
    counts: dict[str, int] = {}
    for o in objects:
        if o.stage == "not_selected":
            key = "hC: " + ", ".join(o.rejected_by) if o.rejected_by else o.reason
            counts[key] = counts.get(key, 0) + 1
    return dict(sorted(counts.items(), key=lambda kv: -kv[1]))


def evaluate_task(
    scenario: Scenario,
    goal: TaskGoal,
    task: str,
    *,
    scenes: int,
    seed: int = 0,
    params: ExecutionParams = ExecutionParams(),
    time_step: float | None = DEFAULT_TIME_STEP,
    progress: Callable[[int, ExecutionReport], None] | None = None,
    workers: int = 1,
    ray_address: str | None = None,
    finished: Callable[[int, int], None] | None = None,
    scenes_with_room: bool = False,
) -> EvaluationReport:
    """Execute a goal on `scenes` seeded random scenes (no replay) and gather the figures.

    Each scene depends only on its own seed, so the report is the same whether the scenes
    ran in this process, over local worker processes or on a Ray cluster.

    Args:
        scenario: the world.
        goal: the goal to carry out.
        task: the task (its layouts and true predicate).
        scenes: how many scenes (>= 1).
        seed: scene k is laid out and executed with seed + k.
        params: execution parameters.
        time_step: the plant's time step (s); None keeps the scenario's.
        progress: called with each scene's index and report: as each scene ends when they
            run in this process, for all of them at the end when they are spread out.
        workers: local processes to spread the scenes over.
        ray_address: an existing Ray cluster ("auto", "ray://host:10001", or "local");
            overrides `workers`.
        finished: with several workers or Ray, called as finished(done, total) as scenes end
            (their reports come back together at the end).
        scenes_with_room: set aside the layouts whose target has no room for all the work
            (`scene_layout`); by default each seed's first layout is its scene.
    """
    if scenes < 1:
        raise ValueError(f"scenes={scenes!r} must be >= 1")
    text = scenario_to_yaml(scenario)
    goal_doc = goal.to_json()
    jobs = [(text, goal_doc, task, seed + k, params, time_step, scenes_with_room) for k in range(scenes)]
    if workers == 1 and ray_address is None:
        # In this process, scene by scene, so that progress is reported as each ends.
        reports = []
        for k, args in enumerate(jobs):
            reports.append(scene_job(*args))
            if progress is not None:
                progress(k, reports[-1])
    else:
        reports = run_jobs(scene_job, jobs, workers=workers, ray_address=ray_address, progress=finished)
        if progress is not None:
            for k, report in enumerate(reports):
                progress(k, report)
    step = time_step if time_step is not None else scenario.plant_config.time_step
    return EvaluationReport(task, seed, float(step), tuple(reports), scenes_with_room)


def scene_job(
    scenario_yaml: str, goal_doc: dict[str, Any], task: str, seed: int, params: ExecutionParams,
    time_step: float | None, scenes_with_room: bool,
) -> ExecutionReport:
    """One evaluated scene; the world and planning scene are built once per process."""
    world = cached(("world", scenario_yaml, time_step),
                   lambda: build_world(scenario_from_yaml(scenario_yaml), time_step=time_step))
    plan_scene = cached(("planning-scene", scenario_yaml, params.motion),
                        lambda: PlanningScene(world.scenario, params=params.motion, seed=seed))
    context = world.create_context()
    layout, redrawn = scene_layout(world.scenario, task, seed, params=params, scenes_with_room=scenes_with_room)
    world.apply_layout(context, layout)
    report = execute_task(world, context, TaskGoal.from_json(goal_doc), task, seed=seed, params=params,
                          scene=plan_scene)
    return dataclasses.replace(report, redrawn=redrawn)


# What depends on the machine's speed, not on the seeds: left out when comparing runs.
TIMING_KEYS = ("planning_s_median", "planning_s_max", "realtime_factor_median", "wall_s")


def without_timing(document: dict[str, Any]) -> dict[str, Any]:
    """An evaluation.json document without its wall-clock figures: what must be identical
    for the same seeds however the scenes ran (one process, several, or Ray)."""
    out = {k: v for k, v in document.items() if k not in TIMING_KEYS}
    out["reports"] = [
        {**{k: v for k, v in r.items() if k != "timing"},
         **{part: [{k: v for k, v in o.items() if k != "planning_s"} for o in r.get(part, [])]
            for part in ("objects", "moved_aside")}}
        for r in document.get("reports", [])
    ]
    return out
