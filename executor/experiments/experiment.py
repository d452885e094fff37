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

from executor.parallel import cached, run_jobs
from executor.progress import progress_bar
from executor.teaching.recording import DEFAULT_CACHE, Recorder, record_dataset
from executor.teaching.teachers import TeacherSet, load_teachers
from executor.teaching.teaching import teach_task
from executor.world.camera import make_perceiver
from executor.world.layout import LayoutError, sample_layout
from executor.world.scenario import Scenario, scenario_from_yaml, scenario_to_yaml
from executor.world.tasks import in_task, satisfies
from learning.concepts import ConceptLibrary
from learning.goal import TaskGoal
from learning.learner import GoalLearner, Selection
from learning.metrics import coverage, learning_curve, learning_curves_by_teacher
from perception.files import write_json_atomic, write_text_atomic
from perception.percepts import BASE_PERCEPTS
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
        tolerances: version-space tolerances of the paper's rule also reported for T3-T5
            (the paper's own is 1.0).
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

    # The first tasks ground the library with continuous models only, as in the paper: the
    # paper's rule gets the paper's library (every term grounded), the learner its own (a
    # place grounded in one frame, docs/learner.md); the first tasks' goals are the same.
    library = ConceptLibrary(datasets[tasks[0]].percepts)
    paper_library = ConceptLibrary(datasets[tasks[0]].percepts)
    goals: dict[str, dict[str, TaskGoal]] = {}
    table1: dict[str, dict[str, Any]] = {}
    for task in SOURCE_TASKS:
        result = teach_task(task, scenario=scenario, dataset=datasets[task], library=library, transfer=False)
        teach_task(task, scenario=scenario, dataset=datasets[task], library=paper_library, transfer=False,
                   learner=GoalLearner(paper=True))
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
            # The paper's own rule (eq. 5) with the paper's library, for comparison.
            paper = GoalLearner(library=paper_library, paper=True).fit(demos, task=task)
            row["grounded_paper"] = coverage(paper.goal_, paper.analyses_, learner=paper)
            goals[task]["grounded_paper"] = paper.goal_
        table1[task] = row

    # The paper's rule: how its choice of concepts depends on the version space's tolerance.
    sensitivity: dict[str, Any] = {}
    for tolerance in config.tolerances:
        rows = {}
        for task in TRANSFER_TASKS:
            fitted = GoalLearner(library=paper_library, paper=True, consistency_tolerance=tolerance).fit(
                list(datasets[task].demonstrations), task=task
            )
            rows[task] = {
                "grounded": coverage(fitted.goal_, fitted.analyses_, learner=fitted),
                "grounded_concepts": _concept_names(fitted.selections_, paper_library),
            }
            goals[task][f"grounded_tolerance_{tolerance:g}"] = fitted.goal_
        sensitivity[f"{tolerance:g}"] = rows

    with progress_bar("learning curves", enabled=progress):
        curve_demos = list(datasets[CURVE_TASK].demonstrations)
        curve = {
            "continuous": learning_curve(curve_demos, orderings=config.orderings, seed=config.seed),
            "grounded": learning_curve(curve_demos, library=library, orderings=config.orderings, seed=config.seed),
            "grounded_paper": learning_curve(curve_demos, library=paper_library, orderings=config.orderings,
                                             seed=config.seed, learner=GoalLearner(paper=True)),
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
            "criterion": GoalLearner().criterion,
            "outlier_share": GoalLearner().outlier_share,
            "paper_version_space_tolerance": GoalLearner().consistency_tolerance,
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
            "grounded_paper": curve["grounded_paper"].coverage.tolist(),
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
    from executor.experiments.figures import concept_figure, learning_curve_figure

    learning_curve_figure(results, out / "fig5_learning_curve.png", teachers=config.curve_teachers)
    concept_figure(library, {t: datasets[t] for t in SOURCE_TASKS}, scenario, out / "fig4_concepts.png")
    return results


def _concept_names(selections: Sequence[Selection], library: ConceptLibrary) -> dict[str, str | None]:
    """role:percept -> the concept used ("..., extended" when it grew; None: a new
    continuous model)."""
    names: dict[str, str | None] = {}
    for s in selections:
        key = f"{s.role}:{s.percept}"
        names[key] = (library[s.chosen].name if s.chosen else
                      f"{library[s.extended].name}, extended" if s.extended else None)
    return names


@dataclasses.dataclass(frozen=True, eq=False)
class HeldoutObjects:
    """The objects of fresh scenes as the robot saw them, with the truth about each.

    Attributes:
        values: percept -> (k, m) values of the k objects perception saw (one belief each).
        work: (k,) whether each seen object is the task's work (in the task, not yet done).
        done: (k,) whether each seen object already satisfies the task.
        unseen_work, unseen_done: objects of the scenes that no belief matched, or that
            perception merged with a neighbour, and that are work / are done: they count
            against recall, since no goal can select what perception missed.
        unseen: how many objects perception missed or merged, in all.
        scenes: the number of scenes; objects: every object in them.
        skipped: scenes whose layout could not be drawn (each with its reason).
        names: (k,) each seen object's name, for yardsticks told the truth (the ideal
            observer); no goal is scored by it.
    """

    values: dict[str, np.ndarray]
    work: np.ndarray
    done: np.ndarray
    unseen_work: int
    unseen_done: int
    unseen: int
    scenes: int
    objects: int
    skipped: tuple[str, ...] = ()
    names: tuple[str, ...] = ()

    def to_json(self) -> dict[str, Any]:
        return {
            "values": {k: v.tolist() for k, v in self.values.items()},
            "work": self.work.tolist(),
            "done": self.done.tolist(),
            "unseen_work": self.unseen_work,
            "unseen_done": self.unseen_done,
            "unseen": self.unseen,
            "scenes": self.scenes,
            "objects": self.objects,
            "skipped": list(self.skipped),
            "names": list(self.names),
        }

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> "HeldoutObjects":
        return cls(
            {k: np.asarray(v, dtype=np.float64) for k, v in data["values"].items()},
            np.asarray(data["work"], dtype=bool),
            np.asarray(data["done"], dtype=bool),
            int(data["unseen_work"]),
            int(data["unseen_done"]),
            int(data["unseen"]),
            int(data["scenes"]),
            int(data["objects"]),
            tuple(data.get("skipped", ())),
            tuple(data.get("names", ())),
        )


def observe_heldout(
    recorder: Recorder,
    task: str,
    *,
    scenes: int,
    seed: int,
    progress: Callable[[int, int, str], None] | None = None,
) -> HeldoutObjects:
    """Render and perceive `scenes` fresh random scenes of `task` and record, for every
    object, what the robot saw and what is true."""
    world, scenario = recorder.world, recorder.world.scenario
    spec = scenario.tasks[task]
    percepts = list(BASE_PERCEPTS)
    rng = np.random.default_rng([seed, sum(map(ord, task))])
    values: dict[str, list[np.ndarray]] = {p: [] for p in percepts}
    work_seen: list[bool] = []
    done_seen: list[bool] = []
    names: list[str] = []
    unseen_work = unseen_done = unseen = objects = 0
    skipped: list[str] = []
    for k in range(scenes):
        try:
            layout = sample_layout(scenario, rng, task=task, satisfied_share=0.5)
        except LayoutError as err:
            skipped.append(f"scene {k + 1}: {err}")
            continue
        context = world.create_context()
        world.apply_layout(context, layout)
        perceiver = make_perceiver(world, calibration=recorder.calibration)
        state = recorder.observe(context, perceiver)
        seen = {b.truth: b for b in state.beliefs if b.truth is not None and not b.merged}
        for obj in world.object_truths(context):
            objects += 1
            done = satisfies(obj, spec, scenario, layout.shelf)
            work = in_task(obj, spec, scenario, layout.shelf) and not done
            belief = seen.get(obj.name)
            if belief is None:
                unseen += 1
                unseen_work += work
                unseen_done += done
                continue
            for p in percepts:
                values[p].append(np.asarray(belief.values[p], dtype=np.float64))
            work_seen.append(work)
            done_seen.append(done)
            names.append(obj.name)
        if progress is not None:
            progress(k + 1, scenes, f"{task} scene {k + 1}")
    if scenes and len(skipped) == scenes:
        # Scored on no object, every goal would score 0: a figure of the layout rules.
        raise LayoutError(f"none of task {task}'s {scenes} held-out scenes could be drawn ({skipped[0]}); its "
                          "figures would measure nothing. Place fewer objects in the scenario or loosen its "
                          "layout margins")
    dims = {p: BASE_PERCEPTS[p].dim for p in percepts}
    return HeldoutObjects(
        {p: np.array(v, dtype=np.float64).reshape(-1, dims[p]) for p, v in values.items()},
        np.array(work_seen, dtype=bool),
        np.array(done_seen, dtype=bool),
        unseen_work,
        unseen_done,
        unseen,
        scenes - len(skipped),
        objects,
        tuple(skipped),
        tuple(names),
    )


def score_heldout(observed: HeldoutObjects, goal: TaskGoal) -> dict[str, Any]:
    """Criteria and goal precision and recall of `goal` on held-out objects.

    criteria: the objects hC selects and hE does not hold for, against the task's work;
    goal: the objects hE holds for, against those in the true region. Objects perception
    missed or merged are predicted neither (they count against recall as `unseen`).

    Returns:
        criteria_precision, criteria_recall, goal_precision, goal_recall (None when there
        was nothing to divide by), `unseen`, `accuracy` (the share of objects decided
        right: selected or not as the truth says, and done or not) and the counts.
    """
    if len(observed.work):
        achieved = goal.expectation_members(observed.values)
        selected = goal.criteria_members(observed.values) & ~achieved
    else:
        achieved = selected = np.zeros(0, dtype=bool)
    return score_decisions(observed, selected, achieved)


def score_decisions(observed: HeldoutObjects, selected: np.ndarray, achieved: np.ndarray) -> dict[str, Any]:
    """`score_heldout`'s figures of any decisions about the seen objects: which are selected
    as work, which are held done."""
    work, done = observed.work, observed.done
    wtp, wfp = int(np.sum(selected & work)), int(np.sum(selected & ~work))
    wfn = int(np.sum(~selected & work)) + observed.unseen_work
    gtp, gfp = int(np.sum(achieved & done)), int(np.sum(achieved & ~done))
    gfn = int(np.sum(~achieved & done)) + observed.unseen_done
    right = int(np.sum((selected == work) & (achieved == done)))
    # An object perception missed is selected by no goal and held done by none: decided
    # right only when it is neither work nor done (an object cannot be both).
    unseen_right = observed.unseen - observed.unseen_work - observed.unseen_done

    def ratio(a: int, b: int) -> float | None:
        return None if b == 0 else a / b

    return {
        "criteria_precision": ratio(wtp, wtp + wfp),
        "criteria_recall": ratio(wtp, wtp + wfn),
        "goal_precision": ratio(gtp, gtp + gfp),
        "goal_recall": ratio(gtp, gtp + gfn),
        "unseen": observed.unseen,
        "accuracy": ratio(right + unseen_right, observed.objects),
        "counts": {"criteria": {"tp": wtp, "fp": wfp, "fn": wfn}, "goal": {"tp": gtp, "fp": gfp, "fn": gfn}},
    }


def heldout_score(figures: dict[str, Any]) -> float:
    """The held-out score: the mean of criteria precision, criteria recall, goal precision
    and goal recall, a precision with nothing predicted counting 0 (a recall with nothing
    to find is left out of the mean)."""
    parts = [figures["criteria_precision"] or 0.0, figures["goal_precision"] or 0.0]
    parts += [figures[k] for k in ("criteria_recall", "goal_recall") if figures[k] is not None]
    return float(np.mean(parts))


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

    An object of a scene that perception missed or merged counts against recall (criteria
    and goal) when it is work or done, as `unseen`: no goal selects what the robot did
    not see.

    Returns:
        For each goal (e.g. "continuous", "grounded"): criteria_precision,
        criteria_recall, goal_precision, goal_recall, unseen, accuracy and the counts
        behind them; plus the number of scenes, objects and unseen objects. The figures of
        the goal the product would use (grounded where there is one) are repeated at the
        top level.
    """
    observed = observe_heldout(recorder, task, scenes=scenes, seed=seed, progress=progress)
    result: dict[str, Any] = {"scenes": observed.scenes, "objects": observed.objects, "unseen": observed.unseen}
    for kind, goal in goals.items():
        result[kind] = score_heldout(observed, goal)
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
        f"{' and '.join(SOURCE_TASKS)}, one choice per percept and role; the paper's rule: eq. 5 with the "
        "same concepts.",
        "",
        "| task | paper continuous | paper grounded | ours continuous | ours grounded | ours grounded, the paper's rule "
        "| demonstrations (paper) | ours kept / recorded |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for task, row in results["table1"].items():
        paper = PAPER_TABLE1.get(task, {})
        p_cont = f"{paper['continuous']:.2f}%" if paper.get("continuous") is not None else "–"
        p_grnd = f"{paper['grounded']:.2f}%" if paper.get("grounded") is not None else "–"
        lines.append(
            f"| {task} | {p_cont} | {p_grnd} | {_percent(row['continuous'])} | {_percent(row.get('grounded'))} "
            f"| {_percent(row.get('grounded_paper'))} "
            f"| {paper.get('examples', '–')} | {row['demonstrations']} / {row['recorded']} |"
        )
    lines.append("")
    return "\n".join(lines)
