"""The experiment with questions: n demonstrations and q questions against n + q
demonstrations, and against q random questions.

For every task (default: those of the scenario with `transfer_from`) and each of K random
orderings of its recorded demonstrations, the grounded learner learns from the first n
(2) and then asks q = 1, 2, ... questions (`learning.questions.AskingLearner`), each in a
fresh scene of the task's own (`executor.asking`), answered by the simulated teacher from
the task's true predicate:

- chosen: the question of the largest information gain per cost (stopping early when none
  gains more than the asker's threshold: "at most q");
- random: a question drawn uniformly from the same pool (the control);
- passive: no questions, the first n + q demonstrations.

Every goal is scored on the fresh held-out scenes of the generalisation experiment
(`observe_heldout` with seed + 1000: never used for questions), by its held-out score
(`heldout_score`); the score of all the demonstrations is the reference. For T3-T5 the
goals of the first orderings are executed too (`scene_job`, the teach-execute scenes),
giving `completion_true` at n + q. Writes questions.json and questions.png.
"""

import dataclasses
import hashlib
import io
import os
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from executor.execution.params import ExecutionParams
from executor.experiments.evaluation import DEFAULT_TIME_STEP, scene_job
from executor.experiments.experiment import (
    heldout_score,
    observe_heldout,
    score_heldout,
)
from executor.experiments.generalisation import suite_tasks
from executor.experiments.teach_execute import (
    SCENE_SEED_OFFSET,
    _ordering_figures,
    _terms_key,
)
from executor.parallel import run_jobs
from executor.teaching.asking import (
    DEFAULT_PLACEMENTS,
    QUESTION_SEED_OFFSET,
    QuestionScene,
    SimulatedTeacher,
    observe_question_scene,
    question_pool,
)
from executor.teaching.recording import DEFAULT_CACHE, Recorder, record_dataset
from executor.teaching.teachers import TeacherSet, load_teachers
from executor.teaching.teaching import source_library
from executor.world.scenario import Scenario, scenario_to_yaml
from learning.demonstration import analyse_demonstrations
from learning.goal import TaskGoal
from learning.learner import DemonstrationTable, GoalLearner
from learning.questions import AskingLearner
from perception.files import write_bytes_atomic, write_json_atomic

ARMS = ("chosen", "random", "passive")
EXECUTED_TASKS = ("T3", "T4", "T5")


@dataclasses.dataclass(frozen=True)
class QuestionsConfig:
    """The protocol.

    Attributes:
        seed: seeds the demonstrations, orderings, question scenes, held-out scenes and the
            random questions.
        orderings: K, random orderings of each task's demonstrations.
        demonstrations: n, the demonstrations learned from before asking.
        q_values: the numbers of questions the held-out score is measured at (0: none).
        heldout_scenes: fresh scenes per task for the score.
        question_scenes: fresh scenes per task to ask in (ordering k's i-th question is
            asked in scene (k q_max + i) mod this).
        placements: placement spots per question scene.
        min_gain: the asker's threshold (nats).
        wrong_answer_rate: the simulated teacher's share of wrong answers.
        execute_tasks: the tasks whose goals are executed too (those measured).
        execute_orderings: the first orderings whose goals are executed (0: none).
        execute_scenes: the scenes each is executed in.
        teacher_names: which teachers demonstrate (default: all of the teachers file).
        per_teacher: demonstrations per teacher and task (default: the file's).
        time_step: the plant's time step of the executions (s).
    """

    seed: int = 0
    orderings: int = 20
    demonstrations: int = 2
    q_values: tuple[int, ...] = (0, 1, 2, 3, 5)
    heldout_scenes: int = 25
    question_scenes: int = 10
    placements: int = DEFAULT_PLACEMENTS
    min_gain: float = 0.02
    wrong_answer_rate: float = 0.0
    execute_tasks: tuple[str, ...] = EXECUTED_TASKS
    execute_orderings: int = 2
    execute_scenes: int = 1
    teacher_names: tuple[str, ...] | None = None
    per_teacher: int | None = None
    time_step: float = DEFAULT_TIME_STEP

    def __post_init__(self) -> None:
        for key in ("orderings", "demonstrations", "heldout_scenes", "question_scenes"):
            value = getattr(self, key)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{key}={value!r} must be an integer >= 1")
        for key in ("execute_orderings", "execute_scenes", "placements"):
            value = getattr(self, key)
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise ValueError(f"{key}={value!r} must be an integer >= 0")
        if not self.q_values or any(isinstance(q, bool) or not isinstance(q, int) or q < 0 for q in self.q_values):
            raise ValueError(f"q_values={self.q_values!r} must be integers >= 0")
        if list(self.q_values) != sorted(set(self.q_values)):
            raise ValueError(f"q_values={self.q_values!r} must rise, each once")
        if not 0.0 <= self.wrong_answer_rate < 0.5:
            raise ValueError(f"wrong_answer_rate={self.wrong_answer_rate!r} must be in [0, 0.5)")


def run_questions(
    scenario: Scenario,
    out: str | os.PathLike,
    *,
    tasks: Sequence[str] | None = None,
    config: QuestionsConfig | None = None,
    teachers: TeacherSet | None = None,
    learner: GoalLearner | None = None,
    params: ExecutionParams | None = None,
    cache_dir: str | os.PathLike | None = DEFAULT_CACHE,
    workers: int = 1,
    ray_address: str | None = None,
    progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Run the experiment; write questions.json and questions.png into `out`.

    Raises:
        ValueError: an unknown task, or one without transfer_from (no library to ask about).
    """
    began = time.perf_counter()
    config = config or QuestionsConfig()
    params = params or ExecutionParams()
    say = progress or (lambda text: None)
    tasks = suite_tasks(scenario, tasks)
    lone = [t for t in tasks if not scenario.task(t).transfer_from]
    if lone:
        raise ValueError(f"tasks {lone} name no transfer_from tasks: without a library there is nothing to ask "
                         "about; give them transfer_from in the scenario, or leave them out")
    teachers = teachers or load_teachers()
    base = learner or GoalLearner()
    recorder = Recorder.for_scenario(scenario)
    record = {"seed": config.seed, "teachers": teachers, "teacher_names": config.teacher_names,
              "per_teacher": config.per_teacher, "cache_dir": cache_dir, "recorder": recorder}
    results: dict[str, Any] = {}
    executed: dict[tuple[str, str, int, int], TaskGoal] = {}
    for task in tasks:
        t0 = time.perf_counter()
        library = source_library(scenario, task, **record)
        dataset = record_dataset(scenario, task, workers=workers, ray_address=ray_address, **record)
        observed = observe_heldout(recorder, task, scenes=config.heldout_scenes, seed=config.seed + 1000)
        scenes = [s for s in (observe_question_scene(recorder, task, seed=config.seed, index=i)
                              for i in range(config.question_scenes)) if s is not None]
        if not scenes:
            raise ValueError(f"no question scene of {task} could be drawn")
        row, goals = measure_task(task, list(dataset.demonstrations), base.clone(library=library), observed, scenes,
                                  scenario, config=config, keep=config.execute_orderings
                                  if task in config.execute_tasks else 0)
        row["dropped"] = len(dataset.dropped)
        row["question_scenes"] = [s.index for s in scenes]
        executed.update(goals)
        results[task] = row
        say(f"{task}: q={row['q']} chosen {_fmt(row['chosen'])} random {_fmt(row['random'])} "
            f"passive {_fmt(row['passive'])} all {row['all_demonstrations']:.2f} ({time.perf_counter() - t0:.0f} s)")
    if executed and config.execute_scenes:
        _execute(scenario, executed, results, config=config, params=params, workers=workers, ray_address=ray_address,
                 say=say)
    document = {
        "protocol": {
            "scenario": scenario.name,
            "seed": config.seed,
            "orderings": config.orderings,
            "demonstrations": config.demonstrations,
            "q": list(config.q_values),
            "heldout_scenes": config.heldout_scenes,
            "heldout_seed": config.seed + 1000,
            "question_scenes": config.question_scenes,
            "question_seed": config.seed + QUESTION_SEED_OFFSET,
            "placements": config.placements,
            "min_gain": config.min_gain,
            "wrong_answer_rate": config.wrong_answer_rate,
            "teachers": list(config.teacher_names or [t.name for t in teachers.teachers]),
            "per_teacher": config.per_teacher or teachers.demonstrations_per_task,
            "sources": {t: list(scenario.task(t).transfer_from) for t in tasks},
            "outlier_share": base.outlier_share,
            "choice_sets": base.choice_sets,
            "execute": {"tasks": [t for t in tasks if t in config.execute_tasks], "orderings": config.execute_orderings,
                        "scenes": config.execute_scenes, "scene_seeds_from": config.seed + SCENE_SEED_OFFSET},
        },
        "tasks": results,
        "seconds": round(time.perf_counter() - began, 1),
    }
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    write_json_atomic(out / "questions.json", document)
    questions_figure(document, out / "questions.png")
    return document


def _fmt(values: Sequence[float]) -> str:
    return " ".join(f"{v:.2f}" for v in values)


def measure_task(
    task: str,
    demonstrations: Sequence[Any],
    learner: GoalLearner,
    observed: Any,
    scenes: Sequence[QuestionScene],
    scenario: Scenario,
    *,
    config: QuestionsConfig,
    keep: int = 0,
) -> tuple[dict[str, Any], dict[tuple[str, str, int, int], TaskGoal]]:
    """The held-out scores of the three arms at each q, averaged over the orderings.

    Returns:
        The task's row of questions.json, and the goals of the first `keep` orderings by
        (task, arm, q, ordering), for execution.
    """
    analyses = analyse_demonstrations(list(demonstrations), learner.percepts, ambiguity_ratio=learner.ambiguity_ratio)
    table = DemonstrationTable.from_analyses(analyses, learner.percepts)
    usable = list(table.analyses)
    total = len(usable)
    n = config.demonstrations
    if total <= n:
        raise ValueError(f"{task} has {total} usable demonstrations: too few to learn from {n} and compare")
    qs = list(config.q_values)
    q_max = max(qs)
    digest = int(hashlib.sha256(task.encode()).hexdigest()[:8], 16)
    rng = np.random.default_rng([config.seed, digest, 21])
    orders = [rng.permutation(total) for _ in range(config.orderings)]
    scores = {arm: np.zeros((config.orderings, len(qs))) for arm in ARMS}
    asked = np.zeros((config.orderings, len(qs)))
    kinds: dict[str, int] = {}
    wrong = 0
    goals: dict[tuple[str, str, int, int], TaskGoal] = {}
    for k, order in enumerate(orders):
        first = [usable[i] for i in order[:n]]
        for arm in ("chosen", "random"):
            asker = AskingLearner(learner, budget=q_max, min_gain=config.min_gain).fit(first, task=task)
            teacher = SimulatedTeacher(scenario, task, config.wrong_answer_rate, seed=config.seed * 1000 + k)
            pick = np.random.default_rng([config.seed, digest, k, 7])
            at = {0: asker.goal_}
            for i in range(1, q_max + 1):
                scene = scenes[(k * q_max + i - 1) % len(scenes)]
                pool = question_pool(asker, scene, scenario,
                                     np.random.default_rng([config.seed + QUESTION_SEED_OFFSET, digest, k, i]),
                                     placements=config.placements)
                if arm == "chosen":
                    chosen = asker.next_question(pool)
                    question = None if chosen is None else chosen.question
                else:
                    fresh = [q for q in pool if q.key() not in [e.question.question.key() for e in asker.exchanges_]]
                    question = fresh[int(pick.integers(len(fresh)))] if fresh else None
                if question is not None:
                    reply = teacher.answer(question, scene)
                    asker.tell(question, reply, by="teacher")
                at[i] = asker.goal_
            for j, q in enumerate(qs):
                scores[arm][k, j] = heldout_score(score_heldout(observed, at[q]))
                if k < keep:
                    goals[task, arm, q, k] = at[q]
            if arm == "chosen":
                asked[k] = [sum(1 for e in asker.exchanges_[:q]) for q in qs]
                for e in asker.exchanges_[:3]:
                    kinds[e.question.question.kind] = kinds.get(e.question.question.kind, 0) + 1
                wrong += teacher.wrong
        passive = learner.clone()
        for j, q in enumerate(qs):
            goal = passive.fit([usable[i] for i in order[: min(n + q, total)]], task=task).goal_
            scores["passive"][k, j] = heldout_score(score_heldout(observed, goal))
            if k < keep:
                goals[task, "passive", q, k] = goal
    everything = learner.clone().fit(usable, task=task).goal_
    row: dict[str, Any] = {
        "demonstrations": n,
        "q": qs,
        **{arm: [round(float(v), 4) for v in scores[arm].mean(axis=0)] for arm in ARMS},
        "all_demonstrations": round(heldout_score(score_heldout(observed, everything)), 4),
        "total_demonstrations": total,
        "asked": [round(float(v), 3) for v in asked.mean(axis=0)],
        "kinds_up_to_3": kinds,
        "spread": {arm: {"min": [round(float(v), 4) for v in scores[arm].min(axis=0)],
                         "max": [round(float(v), 4) for v in scores[arm].max(axis=0)]} for arm in ARMS},
        "wrong_answers_chosen": wrong,
    }
    return row, goals


def _execute(
    scenario: Scenario,
    goals: dict[tuple[str, str, int, int], TaskGoal],
    results: dict[str, Any],
    *,
    config: QuestionsConfig,
    params: ExecutionParams,
    workers: int,
    ray_address: str | None,
    say: Callable[[str], None],
) -> None:
    """Execute every distinct goal in the teach-execute scenes; completion_true per arm
    and q, the mean over the executed orderings, into each task's row."""
    text = scenario_to_yaml(scenario)
    seeds = [config.seed + SCENE_SEED_OFFSET + j for j in range(config.execute_scenes)]
    keys: dict[tuple[str, str, int], int] = {}
    jobs: list[tuple[Any, ...]] = []
    for (task, _, _, _), goal in goals.items():
        doc = goal.to_json()
        terms = _terms_key(doc)
        for seed in seeds:
            if (task, terms, seed) not in keys:
                keys[task, terms, seed] = len(jobs)
                jobs.append((text, doc, task, seed, params, config.time_step, False))
    t0 = time.perf_counter()
    reports = run_jobs(scene_job, jobs, workers=workers, ray_address=ray_address)
    say(f"executed {len(jobs)} distinct goal x scene pairs in {time.perf_counter() - t0:.0f} s")
    for task in {t for t, _, _, _ in goals}:
        row = results[task]
        completion: dict[str, list[float | None]] = {}
        for arm in ARMS:
            values = []
            for q in row["q"]:
                per_ordering = []
                for k in range(config.execute_orderings):
                    goal = goals.get((task, arm, q, k))
                    if goal is None:
                        continue
                    found = [reports[keys[task, _terms_key(goal.to_json()), s]] for s in seeds]
                    per_ordering.append(_ordering_figures(found)["completion_true"])
                defined = [v for v in per_ordering if v is not None]
                values.append(round(float(np.mean(defined)), 4) if defined else None)
            completion[arm] = values
        row["completion_true"] = completion
        row["executions"] = sum(1 for (t, _, _) in keys if t == task)


def questions_figure(document: dict[str, Any], path: str | os.PathLike) -> None:
    """The held-out score against the number of questions, a panel per task: chosen
    questions, random questions, and passive demonstrations at the same total count."""
    import math

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tasks = document["tasks"]
    cols = min(4, len(tasks))
    rows = math.ceil(len(tasks) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.6 * cols, 3.0 * rows), squeeze=False)
    n = document["protocol"]["demonstrations"]
    for ax, (task, row) in zip(axes.flat, tasks.items()):
        q = row["q"]
        ax.plot(q, row["chosen"], "b-o", ms=4, label="n + q chosen questions")
        ax.plot(q, row["random"], "-s", color="tab:orange", ms=4, label="n + q random questions")
        ax.plot(q, row["passive"], "g--^", ms=4, label="n + q demonstrations")
        ax.axhline(row["all_demonstrations"], color="grey", lw=1, ls=":",
                   label="all demonstrations")
        ax.axhline(0.95, color="k", lw=0.6, alpha=0.4)
        ax.set_title(f"{task} (n = {n}; all = {row['total_demonstrations']})", fontsize=9)
        ax.set_xticks(q)
        ax.set_xlabel("q")
        ax.set_ylim(min(0.5, min(min(row[a]) for a in ARMS) - 0.02), 1.01)
        ax.grid(alpha=0.3)
    for ax in axes.flat[len(tasks):]:
        ax.axis("off")
    axes.flat[0].set_ylabel("held-out score")
    axes.flat[0].legend(loc="lower right", fontsize=6)
    protocol = document["protocol"]
    fig.suptitle(f"{n} demonstrations + q questions ({protocol['scenario']}, mean over {protocol['orderings']} "
                 f"orderings, {protocol['heldout_scenes']} held-out scenes)", fontsize=10)
    fig.tight_layout()
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    write_bytes_atomic(path, buffer.getvalue())
