"""The paper's experiment, re-run in simulation, and extended with held-out accuracy.

Protocol (Chao, Cakmak & Thomaz 2011, sections III-IV): five teachers give eight
demonstrations of each of T1-T5; T1 and T2 are learned with continuous models only and
grounded into a concept library; T3-T5 are learned with and without it. Reported:
Table I (coverage of each task's data, continuous and grounded), the learning curve of T5
(coverage of all T5 data against n, averaged over 20 orderings, combined and per
teacher), the concepts with their automatic labels, and, beyond the paper, the held-out
accuracy of every learned goal on fresh random scenes perceived through the camera:

- criteria: the objects the robot would work on (hC holds and hE does not yet) against
  the true work (the object qualifies, lies at the task's source and is not yet in the
  target region);
- goal: hE against the true target region, on every perceived object.
"""

import dataclasses
import math
import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from executor.layout import sample_layout
from executor.perception_eval import make_perceiver
from executor.progress import progress_bar
from executor.recording import DEFAULT_CACHE, Recorder, record_dataset
from executor.parallel import cached, run_jobs
from executor.scenario import Scenario, scenario_from_yaml, scenario_to_yaml
from executor.tasks import in_task, satisfies
from executor.teachers import TeacherSet, load_teachers
from executor.teaching import teach_task
from learning.concepts import ConceptLibrary
from learning.goal import TaskGoal
from learning.learner import GoalLearner, Selection
from learning.metrics import coverage, learning_curve, learning_curves_by_teacher
from perception.files import write_json_atomic, write_text_atomic
from perception.state import Dataset

SOURCE_TASKS = ("T1", "T2")
TRANSFER_TASKS = ("T3", "T4", "T5")
CURVE_TASK = "T5"
# The paper's Table I (coverage, %) and the numbers of examples it kept per task.
PAPER_TABLE1 = {
    "T1": {"continuous": 88.00, "grounded": None, "examples": 25},
    "T2": {"continuous": 85.71, "grounded": None, "examples": 35},
    "T3": {"continuous": 83.78, "grounded": 86.49, "examples": 37},
    "T4": {"continuous": 75.00, "grounded": 77.27, "examples": 44},
    "T5": {"continuous": 72.50, "grounded": 75.00, "examples": 40},
}


@dataclasses.dataclass(frozen=True)
class ExperimentConfig:
    """The experiment's protocol.

    Attributes:
        seed: seeds demonstrations, orderings and held-out scenes.
        orderings: random orderings averaged in each learning curve (the paper: 20).
        heldout_scenes: fresh scenes per task for held-out accuracy (9 objects each: 25 scenes
            judge 225 objects and their placements).
        teacher_names: which teachers demonstrate (default: all in the teachers file).
        per_teacher: demonstrations per teacher and task (default: the file's, 8).
        curve_teachers: how many individual teachers' curves to draw (the paper: 3).
        tolerances: version-space tolerances also reported for T3-T5 (the protocol's own
            is the learner's default, the paper's 1.0).
    """

    seed: int = 0
    orderings: int = 20
    heldout_scenes: int = 25
    teacher_names: tuple[str, ...] | None = None
    per_teacher: int | None = None
    curve_teachers: int = 3
    tolerances: tuple[float, ...] = (0.95,)


def run_experiment(
    scenario: Scenario,
    out: str | os.PathLike,
    *,
    config: ExperimentConfig = ExperimentConfig(),
    teachers: TeacherSet | None = None,
    cache_dir: str | os.PathLike | None = DEFAULT_CACHE,
    progress: bool = True,
    workers: int = 1,
    ray_address: str | None = None,
) -> dict[str, Any]:
    """Run the whole experiment and write results.json, table1.md, the figures and
    concepts.json into `out`. Returns the results document.

    `workers` local processes, or the Ray cluster at `ray_address`, record the teachers'
    demonstrations and render the held-out scenes; the results are the same either way.
    """
    out = Path(out)
    teachers = teachers or load_teachers()
    local = workers == 1 and ray_address is None
    recorder = Recorder.for_scenario(scenario) if local else None
    tasks = [t for t in ("T1", "T2", "T3", "T4", "T5") if t in scenario.tasks]
    missing = [t for t in SOURCE_TASKS + (CURVE_TASK,) if t not in scenario.tasks]
    if missing:
        raise ValueError(f"the paper's experiment needs tasks {missing}, which the scenario lacks")
    datasets: dict[str, Dataset] = {}
    for task in tasks:
        with progress_bar(f"recording {task} demonstrations", enabled=progress) as update:
            datasets[task] = record_dataset(
                scenario,
                task,
                seed=config.seed,
                teachers=teachers,
                teacher_names=config.teacher_names,
                per_teacher=config.per_teacher,
                recorder=recorder,
                cache_dir=cache_dir,
                progress=update,
                workers=workers,
                ray_address=ray_address,
            )

    # The first tasks ground the library with continuous models only, as in the paper.
    library = ConceptLibrary(datasets[tasks[0]].percepts)
    goals: dict[str, dict[str, TaskGoal]] = {}
    table1: dict[str, dict[str, Any]] = {}
    for task in SOURCE_TASKS:
        result = teach_task(task, scenario=scenario, dataset=datasets[task], library=library, transfer=False)
        goals[task] = {"continuous": result.goal}
    for task in tasks:
        demos = list(datasets[task].demonstrations)
        recorded = len(demos) + len(datasets[task].dropped)
        row: dict[str, Any] = {"demonstrations": len(demos), "recorded": recorded}
        continuous = GoalLearner().fit(demos, task=task)
        row["continuous"] = coverage(continuous.goal_, continuous.analyses_, learner=continuous)
        goals.setdefault(task, {})["continuous"] = goals.get(task, {}).get("continuous", continuous.goal_)
        if task in TRANSFER_TASKS:
            grounded = GoalLearner(library=library).fit(demos, task=task)
            row["grounded"] = coverage(grounded.goal_, grounded.analyses_, learner=grounded)
            row["grounded_concepts"] = _concept_names(grounded.selections_, library)
            goals[task]["grounded"] = grounded.goal_
        table1[task] = row

    # Beyond the paper: how the choice of concepts depends on the version space's tolerance.
    sensitivity: dict[str, Any] = {}
    for tolerance in config.tolerances:
        rows = {}
        for task in TRANSFER_TASKS:
            fitted = GoalLearner(library=library, consistency_tolerance=tolerance).fit(
                list(datasets[task].demonstrations), task=task
            )
            rows[task] = {
                "grounded": coverage(fitted.goal_, fitted.analyses_, learner=fitted),
                "grounded_concepts": _concept_names(fitted.selections_, library),
            }
            goals[task][f"grounded_tolerance_{tolerance:g}"] = fitted.goal_
        sensitivity[f"{tolerance:g}"] = rows

    with progress_bar("learning curves", enabled=progress):
        curve_demos = list(datasets[CURVE_TASK].demonstrations)
        curve = {
            "continuous": learning_curve(curve_demos, orderings=config.orderings, seed=config.seed),
            "grounded": learning_curve(curve_demos, library=library, orderings=config.orderings, seed=config.seed),
        }
        per_teacher = {
            kind: learning_curves_by_teacher(
                curve_demos, library=lib, orderings=config.orderings, seed=config.seed
            )
            for kind, lib in (("continuous", None), ("grounded", library))
        }

    heldout: dict[str, Any] = {}
    total = len(tasks) * config.heldout_scenes
    with progress_bar("held-out scenes", total=total, enabled=progress) as update:
        if local:
            for i, task in enumerate(tasks):
                heldout[task] = heldout_accuracy(
                    recorder,
                    task,
                    goals[task],
                    scenes=config.heldout_scenes,
                    seed=config.seed + 1000,
                    progress=lambda k, n, m, i=i: update(i * config.heldout_scenes + k, total, m),
                )
        else:
            text = scenario_to_yaml(scenario)
            jobs = [
                (text, task, {k: g.to_json() for k, g in goals[task].items()}, config.heldout_scenes, config.seed + 1000)
                for task in tasks
            ]
            found = run_jobs(_heldout_job, jobs, workers=workers, ray_address=ray_address,
                             progress=lambda d, n: update(d * config.heldout_scenes, total, f"{d} of {n} tasks"))
            heldout = dict(zip(tasks, found))

    concepts = [
        {
            "id": c.id,
            "label": c.name,
            "auto_label": c.auto_label,
            "base_percept": c.base_percept,
            "task": c.task,
            "role": c.role,
            "n_demonstrations": c.n_demonstrations,
            "informativeness": library.informativeness(c),
            "parents": [p.id for p in library.parents(c)],
        }
        for c in library
    ]
    results = {
        "protocol": {
            "seed": config.seed,
            "version_space_tolerance": GoalLearner().consistency_tolerance,
            "min_informativeness": GoalLearner().min_informativeness,
            "extension_support": GoalLearner().extension_support,
            "orderings": config.orderings,
            "heldout_scenes": config.heldout_scenes,
            "teachers": list(config.teacher_names or [t.name for t in teachers.teachers]),
            "per_teacher": config.per_teacher or teachers.demonstrations_per_task,
            "source_tasks": list(SOURCE_TASKS),
            "scenario": scenario.name,
        },
        "table1": table1,
        "paper_table1": PAPER_TABLE1,
        "learning_curve": {
            "task": CURVE_TASK,
            "n": curve["continuous"].n.tolist(),
            "continuous": curve["continuous"].coverage.tolist(),
            "grounded": curve["grounded"].coverage.tolist(),
            "per_teacher": {
                t: {
                    "n": per_teacher["continuous"][t].n.tolist(),
                    "continuous": per_teacher["continuous"][t].coverage.tolist(),
                    "grounded": per_teacher["grounded"][t].coverage.tolist(),
                }
                for t in per_teacher["continuous"]
            },
        },
        "concepts": concepts,
        "heldout": heldout,
        "tolerance_sensitivity": sensitivity,
        "dropped": {t: [dataclasses.asdict(d) for d in datasets[t].dropped] for t in tasks},
    }
    out.mkdir(parents=True, exist_ok=True)
    write_json_atomic(out / "results.json", results)
    library.save(out / "concepts.json")
    write_text_atomic(out / "table1.md", table1_markdown(results))
    from executor.figures import concept_figure, learning_curve_figure

    learning_curve_figure(results, out / "fig5_learning_curve.png", teachers=config.curve_teachers)
    concept_figure(library, {t: datasets[t] for t in SOURCE_TASKS}, scenario, out / "fig4_concepts.png")
    return results


def _concept_names(selections: Sequence[Selection], library: ConceptLibrary) -> dict[str, str | None]:
    """role:percept -> the concept used ("..., extended" when it grew; None: continuous)."""
    names: dict[str, str | None] = {}
    for s in selections:
        key = f"{s.role}:{s.percept}"
        names[key] = (library[s.chosen].name if s.chosen else
                      f"{library[s.extended].name}, extended" if s.extended else None)
    return names


def heldout_accuracy(
    recorder: Recorder,
    task: str,
    goals: dict[str, TaskGoal],
    *,
    scenes: int,
    seed: int,
    progress: Callable[[int, int, str], None] | None = None,
) -> dict[str, Any]:
    """Precision and recall of learned goals on fresh random scenes, seen by the camera.

    Returns:
        For each goal (e.g. "continuous", "grounded"): criteria_precision,
        criteria_recall, goal_precision, goal_recall and the counts behind them; plus the
        number of scenes and objects. The figures of the goal the product would use
        (grounded where there is one) are repeated at the top level.
    """
    world, scenario = recorder.world, recorder.world.scenario
    spec = scenario.tasks[task]
    rng = np.random.default_rng([seed, sum(map(ord, task))])
    counts = {kind: {"work": [0, 0, 0], "goal": [0, 0, 0]} for kind in goals}  # tp, fp, fn
    objects = 0
    for k in range(scenes):
        layout = sample_layout(scenario, rng, task=task, satisfied_share=0.5)
        context = world.create_context()
        world.apply_layout(context, layout)
        perceiver = make_perceiver(world, calibration=recorder.calibration)
        state = recorder.observe(context, perceiver)
        truth = {o.name: o for o in world.object_truths(context)}
        for b in state.beliefs:
            if b.truth is None or b.merged:
                continue
            obj = truth[b.truth]
            done = satisfies(obj, spec, scenario, layout.shelf)
            work = in_task(obj, spec, scenario, layout.shelf) and not done
            objects += 1
            for kind, goal in goals.items():
                achieved = goal.evaluate_expectations(b).satisfied
                selected = goal.evaluate_criteria(b).satisfied and not achieved
                for key, predicted, actual in (("work", selected, work), ("goal", achieved, done)):
                    c = counts[kind][key]
                    c[0] += predicted and actual
                    c[1] += predicted and not actual
                    c[2] += actual and not predicted
        if progress is not None:
            progress(k + 1, scenes, f"{task} scene {k + 1}")

    def ratio(a: int, b: int) -> float | None:
        return None if b == 0 else a / b

    result: dict[str, Any] = {"scenes": scenes, "objects": objects}
    for kind, c in counts.items():
        (wtp, wfp, wfn), (gtp, gfp, gfn) = c["work"], c["goal"]
        result[kind] = {
            "criteria_precision": ratio(wtp, wtp + wfp),
            "criteria_recall": ratio(wtp, wtp + wfn),
            "goal_precision": ratio(gtp, gtp + gfp),
            "goal_recall": ratio(gtp, gtp + gfn),
            "counts": {"criteria": {"tp": wtp, "fp": wfp, "fn": wfn}, "goal": {"tp": gtp, "fp": gfp, "fn": gfn}},
        }
    result["goal_used"] = "grounded" if "grounded" in goals else "continuous"
    result.update({k: v for k, v in result[result["goal_used"]].items() if k != "counts"})
    return result


def _heldout_job(scenario_yaml: str, task: str, goals: dict[str, dict], scenes: int, seed: int) -> dict[str, Any]:
    """`heldout_accuracy` in a worker process, on a world built once per process."""
    recorder = cached(("recorder", scenario_yaml), lambda: Recorder.for_scenario(scenario_from_yaml(scenario_yaml)))
    return heldout_accuracy(recorder, task, {k: TaskGoal.from_json(g) for k, g in goals.items()}, scenes=scenes, seed=seed)


def _percent(value: float | None) -> str:
    return "–" if value is None or (isinstance(value, float) and math.isnan(value)) else f"{100 * value:.2f}%"


def table1_markdown(results: dict[str, Any]) -> str:
    """The paper's Table I beside ours."""
    lines = [
        "# Table I: coverage with and without grounded concepts",
        "",
        "Coverage: the share of a task's usable demonstrations whose start belief satisfies hC and whose "
        "end belief satisfies hE, learned from all of them. Grounded: with the concepts grounded from "
        f"{' and '.join(SOURCE_TASKS)}.",
        "",
        "| task | paper continuous | paper grounded | ours continuous | ours grounded | demonstrations (paper) | ours kept / recorded |",
        "|---|---|---|---|---|---|---|",
    ]
    for task, row in results["table1"].items():
        paper = PAPER_TABLE1.get(task, {})
        p_cont = f"{paper['continuous']:.2f}%" if paper.get("continuous") is not None else "–"
        p_grnd = f"{paper['grounded']:.2f}%" if paper.get("grounded") is not None else "–"
        lines.append(
            f"| {task} | {p_cont} | {p_grnd} | {_percent(row['continuous'])} | {_percent(row.get('grounded'))} "
            f"| {paper.get('examples', '–')} | {row['demonstrations']} / {row['recorded']} |"
        )
    lines.append("")
    return "\n".join(lines)
