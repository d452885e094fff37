"""Teaching a task: record (or load) demonstrations, learn the goal, ground new concepts.

`teach_task` is what `grounded teach`, `execute`, `evaluate`, `demo` and `experiment`
share: the simulated teachers demonstrate (or a dataset file is loaded), the learner fits
hC and hE with the concept library (or without, for the tasks that ground the first
concepts, as the paper did with T1 and T2), and the models that fell back to continuous
ones become new concepts with automatic labels.
"""

import dataclasses
import os
from collections.abc import Sequence
from pathlib import Path

from executor.teaching.labels import label_concepts
from executor.teaching.recording import DEFAULT_CACHE, Progress, Recorder, record_dataset
from executor.teaching.teachers import TeacherSet
from executor.world.scenario import Scenario
from learning.concepts import Concept, ConceptLibrary, MergeResult
from learning.goal import GoalTerm, TaskGoal
from learning.learner import GoalLearner, NoUsableDemonstrationsError
from learning.metrics import coverage
from perception.files import DataFormatError
from perception.state import Dataset


@dataclasses.dataclass(frozen=True, eq=False)
class TeachResult:
    """What teaching a task produced.

    Attributes:
        task: the task.
        goal: the learned goal (its terms name the concepts they use or became).
        learner: the fitted learner (selections with ranked candidates, rejections).
        dataset: the demonstrations it learned from.
        new_concepts: concepts grounded from this task.
        coverage: the goal's coverage of its own demonstrations.
    """

    task: str
    goal: TaskGoal
    learner: GoalLearner
    dataset: Dataset
    new_concepts: tuple[Concept, ...]
    coverage: float


def teach_task(
    task: str,
    *,
    scenario: Scenario,
    seed: int = 0,
    library: ConceptLibrary | None = None,
    transfer: bool = True,
    dataset: Dataset | None = None,
    teachers: TeacherSet | None = None,
    teacher_names: Sequence[str] | None = None,
    per_teacher: int | None = None,
    max_demonstrations: int | None = None,
    recorder: Recorder | None = None,
    cache_dir: str | os.PathLike | None = DEFAULT_CACHE,
    learner: GoalLearner | None = None,
    progress: Progress | None = None,
) -> TeachResult:
    """Teach `task` and ground what was learned.

    Args:
        task: the task to teach (a key of `scenario.tasks`).
        scenario: the world.
        seed: seeds the demonstrations.
        library: the concept library; new concepts are grounded into it (None: learn with
            continuous models only and ground nothing).
        transfer: learn with the library's concepts (False: continuous models only, then
            ground them, as the paper did for the first tasks).
        dataset: demonstrations to learn from instead of recording (e.g. a real robot's).
        teachers, teacher_names, per_teacher: who demonstrates and how often (see
            `record_dataset`).
        max_demonstrations: learn from only the first n usable demonstrations.
        recorder: a built world to reuse.
        cache_dir: the dataset cache (None: always record).
        learner: a learner whose parameters to use (its library is replaced).
        progress: called after each recorded demonstration.
    """
    if dataset is None:
        dataset = record_dataset(
            scenario,
            task,
            seed=seed,
            teachers=teachers,
            teacher_names=teacher_names,
            per_teacher=per_teacher,
            recorder=recorder,
            cache_dir=cache_dir,
            progress=progress,
        )
    demos = [d for d in dataset.demonstrations if not d.task or d.task == task]
    if dataset.demonstrations and not demos:
        others = sorted({d.task for d in dataset.demonstrations})
        raise DataFormatError(
            "demonstrations[].task",
            f"no demonstration is of task {task!r}, only of {', '.join(map(repr, others))}; pass the task "
            "they are of (--task), or set their \"task\" to this one",
        )
    if max_demonstrations is not None:
        if max_demonstrations < 1:
            raise ValueError(f"max_demonstrations={max_demonstrations!r} must be >= 1")
        demos = demos[:max_demonstrations]
    if not demos and dataset.dropped:
        raise NoUsableDemonstrationsError(task, [], dropped=[d.reason for d in dataset.dropped])
    base = learner or GoalLearner(percepts=dataset.percepts)
    fitted = base.clone(percepts=dataset.percepts, library=library if transfer else None).fit(demos, task=task)
    fit_coverage = coverage(fitted.goal_, fitted.analyses_, learner=fitted)
    new: list[Concept] = []
    if library is not None:
        new = fitted.ground(library)
        label_concepts(new, scenario, dataset)
        # The goal's terms carry the labels of the concepts they became.
        fitted.goal_ = dataclasses.replace(
            fitted.goal_,
            criteria=tuple(_relabel(t, library) for t in fitted.goal_.criteria),
            expectations=tuple(_relabel(t, library) for t in fitted.goal_.expectations),
        )
    return TeachResult(task, fitted.goal_, fitted, dataset, tuple(new), fit_coverage)


def _relabel(term, library: ConceptLibrary):
    if term.concept_id is None or term.concept_id not in library:
        return term
    return dataclasses.replace(term, label=library[term.concept_id].name)


def with_merged_ids(result: TeachResult, merged: MergeResult, library: ConceptLibrary) -> TeachResult:
    """The teaching result with its goal referring to the ids its new concepts got when
    they were merged into the library file (`ConceptLibrary.save_merged`), and the labels
    the concepts have there now.

    Only the goal's terms name concepts by id: the selections name the concepts the task
    was learned with, which keep their ids, and the hierarchy is computed from the regions.
    `result.new_concepts` are the library's own objects, renamed by the merge already.
    """

    def remap(term: GoalTerm) -> GoalTerm:
        if term.concept_id is None:
            return term
        return _relabel(dataclasses.replace(term, concept_id=merged.renamed.get(term.concept_id, term.concept_id)),
                        library)

    goal = dataclasses.replace(
        result.goal,
        criteria=tuple(remap(t) for t in result.goal.criteria),
        expectations=tuple(remap(t) for t in result.goal.expectations),
    )
    result.learner.goal_ = goal
    return dataclasses.replace(result, goal=goal)


def write_teaching(result: TeachResult, out: str | os.PathLike) -> dict[str, Path]:
    """Write the learned goal (JSON, with the selections) and a human-readable summary."""
    from perception.files import write_text_atomic

    out = Path(out)
    goal_path = result.goal.save(
        out / f"goal_{result.task}.json",
        selections=[s.to_json() for s in result.learner.selections_],
        rejected=[{"id": a.demo_id, "reason": a.reason} for a in result.learner.rejected_],
        coverage=result.coverage,
    )
    lines = [result.learner.summary(), f"  coverage of its demonstrations: {result.coverage:.1%}"]
    if result.dataset.dropped:
        lines.append(f"  {len(result.dataset.dropped)} demonstrations dropped while recording:")
        lines += [f"    - {d.id}: {d.reason}" for d in result.dataset.dropped]
    if result.new_concepts:
        lines.append("  new concepts: " + ", ".join(f"{c.id} {c.name!r} ({c.base_percept})" for c in result.new_concepts))
    held_back = getattr(result.learner, "held_back_", {})  # set when the task was grounded
    if held_back:
        lines.append("  not grounded: " + ", ".join(f"{percept} ({role}: {why})"
                                                    for (role, percept), why in sorted(held_back.items())))
    summary_path = write_text_atomic(out / f"summary_{result.task}.txt", "\n".join(lines) + "\n")
    return {"goal": goal_path, "summary": summary_path}


def source_library(
    scenario: Scenario,
    task: str,
    *,
    seed: int = 0,
    teachers: TeacherSet | None = None,
    teacher_names: Sequence[str] | None = None,
    per_teacher: int | None = None,
    recorder: Recorder | None = None,
    cache_dir: str | os.PathLike | None = DEFAULT_CACHE,
    progress: Progress | None = None,
) -> ConceptLibrary | None:
    """The concept library `task` is learned with: its `transfer_from` tasks taught by the
    teachers with continuous models only and grounded, in the order the scenario names
    them (as the paper taught T1 and T2 before T3-T5). None when the task names none.

    Their demonstrations come from the dataset cache when recorded before (the same
    scenario, teachers and seed), so only the first call records; learning and grounding
    them take milliseconds and give the same library every time. `teacher_names` and
    `per_teacher` choose who demonstrates them and how often (see `record_dataset`).
    """
    sources = scenario.task(task).transfer_from
    if not sources:
        return None
    library = ConceptLibrary()
    for source in sources:
        teach_task(source, scenario=scenario, seed=seed, library=library, transfer=False, teachers=teachers,
                   teacher_names=teacher_names, per_teacher=per_teacher, recorder=recorder, cache_dir=cache_dir,
                   progress=progress)
    return library
