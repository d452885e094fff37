"""Generalisation: how learned goals do on tasks and teachers no rule was tuned on.

For every task, the grounded learner (with the library its `transfer_from` tasks ground,
T1 and T2 by default, taught by the default teachers) and the continuous one (the paper's
models, no library) learn from the first n demonstrations of K random orderings, for each
teacher set; every learned goal judges the objects of fresh random scenes seen through the
camera (`observe_heldout`, the same scenes for every learner). The held-out score is the
mean of criteria precision, criteria recall, goal precision and goal recall against the
task's true predicate (`heldout_score`); the four figures and the share of objects decided
right are kept beside it.
"""

import collections
import dataclasses
import hashlib
import os
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from executor.experiments.experiment import SOURCE_TASKS, HeldoutObjects, heldout_score, observe_heldout, score_heldout
from executor.parallel import cached, run_jobs
from executor.teaching.recording import DEFAULT_CACHE, Recorder, record_dataset
from executor.teaching.teachers import TeacherSet
from executor.teaching.teaching import teach_task
from executor.world.scenario import Scenario, scenario_from_yaml, scenario_to_yaml
from learning.concepts import ConceptLibrary
from learning.demonstration import analyse_demonstrations
from learning.learner import DemonstrationTable, GoalLearner
from perception.files import write_json_atomic

FIGURES = ("criteria_precision", "criteria_recall", "goal_precision", "goal_recall", "accuracy")
MODES = ("grounded", "continuous")
DEFAULT_SET = "default"


@dataclasses.dataclass(frozen=True)
class GeneralisationConfig:
    """The protocol.

    Attributes:
        seed: seeds the demonstrations, the orderings and the held-out scenes.
        orderings: K, the random orderings each figure is averaged over (20, as the questions
            experiment: at n = 2 one ordering's score can differ from the mean by 0.3; twenty
            leave a standard error of 0.02-0.04 there, five twice that).
        heldout_scenes: fresh scenes per task.
        n_values: the numbers of demonstrations learned from, besides all of them.
        per_teacher: demonstrations per teacher and task (default: each teachers file's).
    """

    seed: int = 0
    orderings: int = 20
    heldout_scenes: int = 25
    n_values: tuple[int, ...] = (1, 2, 3, 5, 10)
    per_teacher: int | None = None


def default_tasks(scenario: Scenario) -> list[str]:
    """The tasks learned with a library: those naming `transfer_from` tasks."""
    return [t for t, spec in scenario.tasks.items() if spec.transfer_from]


def sources_of(scenario: Scenario, task: str) -> tuple[str, ...]:
    """The tasks whose concepts `task` is learned with (T1 and T2 when it names none)."""
    named = tuple(scenario.task(task).transfer_from)
    if named:
        return named
    missing = [t for t in SOURCE_TASKS if t not in scenario.tasks]
    if missing:
        raise ValueError(f"task {task!r} names no transfer_from tasks, and the scenario lacks {missing} to default to")
    return SOURCE_TASKS


def run_generalisation(
    scenario: Scenario,
    out: str | os.PathLike,
    *,
    teacher_sets: Mapping[str, TeacherSet],
    tasks: Sequence[str] | None = None,
    config: GeneralisationConfig = GeneralisationConfig(),
    learner: GoalLearner | None = None,
    cache_dir: str | os.PathLike | None = DEFAULT_CACHE,
    workers: int = 1,
    ray_address: str | None = None,
    progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Run the suite; write generalisation.json and generalisation.png into `out`.

    Args:
        scenario: the world and its tasks.
        out: the output folder.
        teacher_sets: name -> teachers; the first is the default set, which also teaches
            the source tasks.
        tasks: the tasks to measure (default: `default_tasks`).
        config: the protocol.
        learner: the parameters of both learners (default GoalLearner()).
        cache_dir, workers, ray_address: the dataset cache and where to record and render.
        progress: called with a line of text as each stage ends.

    Returns:
        The results document (also written).
    """
    began = time.perf_counter()
    say = progress or (lambda text: None)
    tasks = suite_tasks(scenario, tasks, teacher_sets)
    base = learner or GoalLearner()
    default_name = next(iter(teacher_sets))
    local = workers == 1 and ray_address is None
    recorder = Recorder.for_scenario(scenario) if local else None

    def record(task: str, teachers: TeacherSet):
        return record_dataset(scenario, task, seed=config.seed, teachers=teachers, per_teacher=config.per_teacher,
                              recorder=recorder, cache_dir=cache_dir, workers=workers, ray_address=ray_address)

    libraries: dict[tuple[str, ...], ConceptLibrary] = {}
    for task in tasks:
        sources = sources_of(scenario, task)
        if sources not in libraries:
            library = ConceptLibrary()
            for source in sources:
                teach_task(source, scenario=scenario, dataset=record(source, teacher_sets[default_name]),
                           library=library, transfer=False, learner=base)
            libraries[sources] = library
            say(f"library from {', '.join(sources)}: {len(library)} concepts")

    observed = observe_tasks(scenario, tasks, config=config, recorder=recorder, workers=workers,
                             ray_address=ray_address, say=say)

    results: dict[str, Any] = {}
    for task in tasks:
        results[task] = {}
        library = libraries[sources_of(scenario, task)]
        for set_name, teachers in teacher_sets.items():
            dataset = record(task, teachers)
            row = measure_task(task, list(dataset.demonstrations), library, observed[task], config=config,
                               learner=base, salt=set_name)
            row["dropped"] = len(dataset.dropped)
            # Why, most common first: a task its teachers cannot demonstrate says so.
            reasons = collections.Counter(d.reason for d in dataset.dropped)
            row["dropped_reasons"] = dict(reasons.most_common(3))
            results[task][set_name] = row
            grounded, continuous = row["grounded"], row["continuous"]
            say(f"{task} {set_name}: n={row['n']} grounded {_fmt(grounded)} continuous {_fmt(continuous)}")
    document = {
        "protocol": {
            **suite_protocol(scenario, config, teacher_sets),
            "sources": {t: list(sources_of(scenario, t)) for t in tasks},
            "criterion": base.criterion,
            "outlier_share": base.outlier_share,
            "choice_sets": base.choice_sets,
        },
        "tasks": results,
        "heldout": {t: {"scenes": o.scenes, "objects": o.objects, "unseen": o.unseen, "skipped": list(o.skipped)}
                    for t, o in observed.items()},
        "seconds": round(time.perf_counter() - began, 1),
    }
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    write_json_atomic(out / "generalisation.json", document)
    from executor.experiments.figures import generalisation_figure

    generalisation_figure(document, out / "generalisation.png")
    return document


def suite_tasks(scenario: Scenario, tasks: Sequence[str] | None,
                teacher_sets: Mapping[str, TeacherSet] | None = None) -> list[str]:
    """The tasks a run measures (default: `default_tasks`), checked (and its teacher sets,
    where it takes them)."""
    tasks = list(tasks) if tasks is not None else default_tasks(scenario)
    unknown = [t for t in tasks if t not in scenario.tasks]
    if unknown:
        raise ValueError(f"unknown tasks {unknown}; the scenario's tasks are {sorted(scenario.tasks)}")
    if not tasks:
        raise ValueError("no task to measure: name some, or give tasks transfer_from in the scenario")
    if teacher_sets is not None and not teacher_sets:
        raise ValueError("no teacher set given")
    return tasks


def suite_protocol(scenario: Scenario, config: GeneralisationConfig,
                   teacher_sets: Mapping[str, TeacherSet]) -> dict[str, Any]:
    """What a run on the suite's demonstrations, orderings and held-out scenes was, for its
    document."""
    return {
        "scenario": scenario.name,
        "seed": config.seed,
        "orderings": config.orderings,
        "heldout_scenes": config.heldout_scenes,
        "n_values": list(config.n_values) + ["all"],
        "teacher_sets": {name: [t.name for t in s.teachers] for name, s in teacher_sets.items()},
    }


def observe_tasks(scenario: Scenario, tasks: Sequence[str], *, config: GeneralisationConfig,
                  recorder: Recorder | None, workers: int = 1, ray_address: str | None = None,
                  say: Callable[[str], None] = lambda text: None) -> dict[str, HeldoutObjects]:
    """Each task's held-out scenes (seed + 1000), seen through the camera: here with
    `recorder`, or in workers when it is None; `say` is told how many objects they hold."""
    seed_scenes = config.seed + 1000
    if recorder is not None:
        observed = {t: observe_heldout(recorder, t, scenes=config.heldout_scenes, seed=seed_scenes) for t in tasks}
    else:
        text = scenario_to_yaml(scenario)
        found = run_jobs(_observe_job, [(text, t, config.heldout_scenes, seed_scenes) for t in tasks],
                         workers=workers, ray_address=ray_address)
        observed = {t: HeldoutObjects.from_json(doc) for t, doc in zip(tasks, found)}
    say(f"held-out scenes observed: {sum(o.objects for o in observed.values())} objects")
    return observed


def orderings(config: GeneralisationConfig, task: str, salt: str, total: int) -> list[np.ndarray]:
    """The K random orderings of a task's `total` usable demonstrations (salted by the
    teacher set's name): the same for every learner and yardstick measured on them."""
    digest = int(hashlib.sha256(f"{task}/{salt}".encode()).hexdigest()[:8], 16)
    rng = np.random.default_rng([config.seed, digest])
    return [rng.permutation(total) for _ in range(config.orderings)]


def n_values(config: GeneralisationConfig, total: int) -> list[int]:
    """The n learned from: the protocol's below `total`, and all of them."""
    return sorted({n for n in config.n_values if n < total} | {total})


def _fmt(values: Sequence[float]) -> str:
    return " ".join(f"{v:.2f}" for v in values)


def measure_task(
    task: str,
    demonstrations: Sequence[Any],
    library: ConceptLibrary,
    observed: HeldoutObjects,
    *,
    config: GeneralisationConfig,
    learner: GoalLearner,
    salt: str = "",
) -> dict[str, Any]:
    """The held-out figures of both learners on one task's demonstrations, at each n,
    averaged over orderings.

    Returns:
        {"n": [...], "grounded": [...], "continuous": [...] (held-out scores),
        "demonstrations": usable demonstrations, "figures": {mode: {figure: [...]}},
        "sem": {mode: [...]} (the held-out score's standard error over the orderings, 0 at
        n = all and with one ordering), "choices": the grounded learner's choice per
        role:percept at n = all}.
    """
    analyses = analyse_demonstrations(list(demonstrations), learner.percepts, ambiguity_ratio=learner.ambiguity_ratio)
    table = DemonstrationTable.from_analyses(analyses, learner.percepts)
    total = len(table)
    row: dict[str, Any] = {"n": [], "grounded": [], "continuous": [], "demonstrations": total,
                           "figures": {m: {f: [] for f in FIGURES} for m in MODES}, "sem": {m: [] for m in MODES}}
    if total == 0:
        return row
    ns = n_values(config, total)
    fitted = {}
    for mode in MODES:
        fit = learner.clone(library=library if mode == "grounded" else None)
        fit._validate_params()
        fit._prepare()
        fit.task_ = task
        fitted[mode] = fit
    orders = orderings(config, task, salt, total)
    for n in ns:
        # All n demonstrations are the same set in every ordering: one fit does.
        subsets = orders[:1] if n == total else orders
        for mode in MODES:
            scores, figures = [], {f: [] for f in FIGURES}
            for order in subsets:
                goal, selections = fitted[mode]._fit_table(table.subset(order[:n]))
                found = score_heldout(observed, goal)
                scores.append(heldout_score(found))
                for f in FIGURES:
                    figures[f].append(found[f])
                if n == total and mode == "grounded":
                    row["choices"] = {f"{s.role}:{s.percept}": s.kind for s in selections}
            row[mode].append(float(np.mean(scores)))
            row["sem"][mode].append(float(np.std(scores, ddof=1) / np.sqrt(len(scores))) if len(scores) > 1 else 0.0)
            for f in FIGURES:
                known = [v for v in figures[f] if v is not None]
                row["figures"][mode][f].append(float(np.mean(known)) if known else None)
        row["n"].append(int(n))
    return row


def _observe_job(scenario_yaml: str, task: str, scenes: int, seed: int) -> dict[str, Any]:
    """`observe_heldout` in a worker process, on a world built once per process."""
    recorder = cached(("recorder", scenario_yaml), lambda: Recorder.for_scenario(scenario_from_yaml(scenario_yaml)))
    return observe_heldout(recorder, task, scenes=scenes, seed=seed).to_json()
