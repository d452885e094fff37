"""The teach-then-execute curve: how many demonstrations until the robot does a task in
new scenes, with the concepts of earlier tasks and without.

For each task and each n, goals are learned from the first n demonstrations of K random
orderings of the task's recorded demonstrations, once with the concept library of the
task's `transfer_from` tasks ("grounded") and once with continuous models only
("continuous"); each goal is executed by the humanoid in the same S fresh scenes (the
first layout of each scene seed, as the scenario draws it), and measured over the whole
task (docs/design.md, "Measures"): `completion_true`, `wrong_move_rate` and the share of the
true work the goal did not select (`missed_share`), each the mean over orderings with its
spread (standard deviation, min and max).

The same goal learned from different orderings (at n = all, or whenever the same concepts
win) is executed once per scene: executions are keyed by the goal's terms and the seed, so
the figures are the same as if each had run, at a fraction of the time. Every scene depends
only on its seed, so the results are the same with one process, several, or Ray.
"""

import dataclasses
import json
import os
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from executor.execution.params import ExecutionParams
from executor.execution.results import ExecutionReport, task_figures
from executor.experiments.evaluation import DEFAULT_TIME_STEP, scene_job
from executor.parallel import run_jobs
from executor.teaching.recording import DEFAULT_CACHE, Recorder, record_dataset
from executor.teaching.teachers import TeacherSet, load_teachers
from executor.teaching.teaching import source_library
from executor.world.scenario import Scenario, scenario_to_yaml
from learning.goal import TaskGoal
from learning.learner import GoalLearner, NoUsableDemonstrationsError
from perception.files import write_json_atomic

MODES = ("grounded", "continuous")
# Scene k of a task is laid out with seed + SCENE_SEED_OFFSET + k: scenes the teachers never
# demonstrated in and `grounded evaluate`'s default seeds do not reach.
SCENE_SEED_OFFSET = 5000


@dataclasses.dataclass(frozen=True)
class TeachExecuteConfig:
    """The protocol of the teach-then-execute curve.

    Attributes:
        tasks: the tasks (each needs `transfer_from` for its grounded curve).
        demos: the numbers of demonstrations learned from; None means all of them.
        orderings: K, random orderings of each task's demonstrations.
        scenes: S, fresh scenes every goal is executed in (the same for every goal of a task).
        seed: seeds the demonstrations, the orderings and the scenes.
        teacher_names: which teachers demonstrate (default: all of the teachers file).
        per_teacher: demonstrations per teacher and task (default: the file's).
        time_step: the plant's time step of the executions (s).
    """

    tasks: tuple[str, ...] = ("T3", "T4", "T5")
    demos: tuple[int | None, ...] = (1, 2, 3, 5, None)
    orderings: int = 2
    scenes: int = 2
    seed: int = 0
    teacher_names: tuple[str, ...] | None = None
    per_teacher: int | None = None
    time_step: float = DEFAULT_TIME_STEP

    def __post_init__(self) -> None:
        if not self.tasks:
            raise ValueError("tasks=() must name at least one task")
        if not self.demos or any(n is not None and n < 1 for n in self.demos):
            raise ValueError(f"demos={self.demos!r} must be numbers >= 1 (None: all)")
        for key in ("orderings", "scenes"):
            value = getattr(self, key)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{key}={value!r} must be an integer >= 1")


def parse_demos(text: str) -> tuple[int | None, ...]:
    """"1,2,3,5,all" -> (1, 2, 3, 5, None).

    Raises:
        ValueError: an entry is neither a number >= 1 nor "all".
    """
    out: list[int | None] = []
    for part in (p.strip() for p in text.split(",")):
        if part == "all":
            out.append(None)
        elif part.isdigit() and int(part) >= 1:
            out.append(int(part))
        else:
            raise ValueError(f"{part!r} in {text!r} is neither a number of demonstrations >= 1 nor 'all'")
    return tuple(out)


def run_teach_execute(
    scenario: Scenario,
    out: str | os.PathLike,
    *,
    config: TeachExecuteConfig = TeachExecuteConfig(),
    teachers: TeacherSet | None = None,
    params: ExecutionParams = ExecutionParams(),
    cache_dir: str | os.PathLike | None = DEFAULT_CACHE,
    workers: int = 1,
    ray_address: str | None = None,
    progress: Callable[[int, int, str], None] | None = None,
) -> dict[str, Any]:
    """Learn, execute and measure every (task, mode, n, ordering), and write
    `teach_execute.json` and `fig_teach_execute.png` into `out`. Returns the document.

    Raises:
        ValueError: a task the scenario lacks, or one without `transfer_from`.
    """
    start = time.perf_counter()
    teachers = teachers or load_teachers()
    for task in config.tasks:
        if not scenario.task(task).transfer_from:
            raise ValueError(f"task {task!r} names no transfer_from tasks, so it has no grounded curve; give it "
                             f"tasks.{task}.transfer_from in the scenario, or leave it out")
    recorder = Recorder.for_scenario(scenario) if workers == 1 and ray_address is None else None
    record = {"seed": config.seed, "teachers": teachers, "cache_dir": cache_dir, "recorder": recorder}
    goals: dict[tuple[str, str, int, int], TaskGoal | None] = {}
    n_values: dict[str, list[int]] = {}
    counts: dict[str, dict[str, int]] = {}
    for task in config.tasks:
        dataset = record_dataset(scenario, task, teacher_names=config.teacher_names, per_teacher=config.per_teacher,
                                 workers=workers, ray_address=ray_address, **record)
        library = source_library(scenario, task, teacher_names=config.teacher_names, per_teacher=config.per_teacher,
                                 **record)
        demos = list(dataset.demonstrations)
        if not demos:
            raise ValueError(f"no usable demonstration of {task} was recorded: {len(dataset.dropped)} dropped")
        n_values[task] = sorted({len(demos) if n is None else min(n, len(demos)) for n in config.demos})
        counts[task] = {"demonstrations": len(demos), "dropped": len(dataset.dropped)}
        rng = np.random.default_rng([config.seed, sum(map(ord, task))])
        orders = [rng.permutation(len(demos)) for _ in range(config.orderings)]
        for mode in MODES:
            learner = GoalLearner(library=library if mode == "grounded" else None)
            for n in n_values[task]:
                for k, order in enumerate(orders):
                    try:
                        goals[task, mode, n, k] = learner.fit([demos[i] for i in order[:n]], task=task).goal_
                    except NoUsableDemonstrationsError:
                        goals[task, mode, n, k] = None

    # One execution per distinct goal and scene.
    text = scenario_to_yaml(scenario)
    scene_seeds = {t: [config.seed + SCENE_SEED_OFFSET + j for j in range(config.scenes)] for t in config.tasks}
    keys: dict[tuple[str, str, int], int] = {}
    jobs: list[tuple[Any, ...]] = []
    for (task, _, _, _), goal in goals.items():
        if goal is None:
            continue
        doc = goal.to_json()
        terms = _terms_key(doc)
        for seed in scene_seeds[task]:
            if (task, terms, seed) not in keys:
                keys[task, terms, seed] = len(jobs)
                jobs.append((text, doc, task, seed, params, config.time_step, False))
    reports = run_jobs(scene_job, jobs, workers=workers, ray_address=ray_address,
                       progress=None if progress is None else (lambda d, n: progress(d, n, f"{d} of {n} executions")))

    tasks_doc: dict[str, Any] = {}
    for task in config.tasks:
        row: dict[str, Any] = {"n": n_values[task], **counts[task], "scene_seeds": scene_seeds[task]}
        for mode in MODES:
            per_ordering: dict[str, list[list[float | None]]] = {"completion_true": [], "wrong_move_rate": [],
                                                                  "missed_share": []}
            for n in n_values[task]:
                cells = {key: [] for key in per_ordering}
                for k in range(config.orderings):
                    goal = goals[task, mode, n, k]
                    found = ([] if goal is None else
                             [reports[keys[task, _terms_key(goal.to_json()), s]] for s in scene_seeds[task]])
                    for key, value in _ordering_figures(found).items():
                        cells[key].append(value)
                for key, values in cells.items():
                    per_ordering[key].append(values)
            row[mode] = {key: _summary(values) for key, values in per_ordering.items()}
            row[mode]["per_ordering"] = per_ordering
        tasks_doc[task] = row
    document = {
        "protocol": {
            "seed": config.seed, "orderings": config.orderings, "scenes": config.scenes,
            "demos": ["all" if n is None else n for n in config.demos], "time_step": config.time_step,
            "teachers": list(config.teacher_names or [t.name for t in teachers.teachers]),
            "per_teacher": config.per_teacher or teachers.demonstrations_per_task,
            "scene_rule": "the first layout of each scene seed, as the scenario draws it",
            "transfer_from": {t: list(scenario.task(t).transfer_from) for t in config.tasks},
            "make_room": params.make_room,
        },
        "tasks": tasks_doc,
        "executions": len(jobs),
        "goals": sum(g is not None for g in goals.values()),
        "wall_s": round(time.perf_counter() - start, 1),
    }
    out = Path(out)
    write_json_atomic(out / "teach_execute.json", document)
    from executor.experiments.figures import teach_execute_figure

    teach_execute_figure(document, out / "fig_teach_execute.png")
    return document


def _terms_key(goal_doc: dict[str, Any]) -> str:
    """What an execution depends on in a goal: its terms (not its provenance)."""
    return json.dumps([goal_doc["criteria"], goal_doc["expectations"]], sort_keys=True)


def _ordering_figures(reports: Sequence[ExecutionReport]) -> dict[str, float | None]:
    """One ordering's figures over its scenes. A goal that could not be learned ran in no
    scene: it did none of the work (completion 0) and missed all of it."""
    if not reports:
        return {"completion_true": 0.0, "wrong_move_rate": None, "missed_share": 1.0}
    f = task_figures([o for r in reports for o in r.objects])
    work = f["true_work"]
    return {"completion_true": f["completion_true"], "wrong_move_rate": f["wrong_move_rate"],
            "missed_share": None if not work else round(f["missed"] / work, 4)}


def _summary(values: list[list[float | None]]) -> dict[str, list[float | None]]:
    """Per n: the mean over orderings and its spread (standard deviation, min, max), of the
    orderings where the figure is defined."""
    out: dict[str, list[float | None]] = {"mean": [], "std": [], "min": [], "max": []}
    for cell in values:
        defined = np.array([v for v in cell if v is not None], dtype=float)
        for key, fn in (("mean", np.mean), ("std", np.std), ("min", np.min), ("max", np.max)):
            out[key].append(None if defined.size == 0 else round(float(fn(defined)), 4))
    return out
