"""What n demonstrations tell at all: the ideal observer (`learning.ideal`) on a scenario's
tasks, beside the learner (docs/learner.md, "What n demonstrations tell").

The observer learns from the same demonstrations, in the same orderings, as the
generalisation experiment's learners, and is scored on the same held-out scenes, by the
same held-out score; it is told each object's kind and colour (from the scenario's names of
the objects perception saw), where an object lies from what perception saw of it (on the
shelf when its point in the shelf's frame is on the shelf's footprint, else the side of the
table by y), and where the task puts objects: its hE is the truth, so its goal precision
and recall are those of the true region, and its score bounds the learner's criteria
figures only.
"""

import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from executor.experiments.experiment import HeldoutObjects, heldout_score, score_decisions
from executor.experiments.generalisation import (
    GeneralisationConfig,
    n_values,
    observe_tasks,
    orderings,
    suite_protocol,
    suite_tasks,
)
from executor.teaching.recording import DEFAULT_CACHE, Recorder, record_dataset
from executor.teaching.teachers import TeacherSet
from executor.world.scenario import Scenario, TaskSpec
from learning.demonstration import analyse_demonstrations
from learning.ideal import (
    LIKELIHOODS,
    PLACES,
    SHELF,
    TABLE_LEFT,
    TABLE_RIGHT,
    IdealObserver,
    SymbolicDemonstration,
    SymbolicObject,
)
from learning.learner import DemonstrationTable, GoalLearner
from perception.files import write_json_atomic
from perception.state import Belief

DEFAULT_BONUSES = (-1.0, 0.0, 1.0, 2.0, 3.0)
# Where a task puts its objects, as symbolic places.
_TARGET_PLACES = {"shelf_top": frozenset({SHELF}), "table": PLACES["table"],
                  "table_left": frozenset({TABLE_LEFT}), "table_right": frozenset({TABLE_RIGHT})}


def symbolic_place(location: Sequence[float], shelf_location: Sequence[float], scenario: Scenario) -> str:
    """"shelf" when the point lies on the shelf's footprint (no table region holds it), else
    the side of the table its y is on (the halves split at y = 0, as the regions do)."""
    hx, hy = 0.5 * np.asarray(scenario.shelf.size, dtype=np.float64)
    if abs(shelf_location[0]) < hx and abs(shelf_location[1]) < hy:
        return SHELF
    return TABLE_LEFT if location[1] >= 0.0 else TABLE_RIGHT


def in_family(spec: TaskSpec) -> bool:
    """Whether the family holds the task's true predicate (one kind or any, one colour or any)."""
    return len(spec.kinds) <= 1 and len(spec.colours) <= 1 and spec.source in ("table", "shelf")


def _symbol(belief: Belief, scenario: Scenario, done_places: frozenset[str]) -> SymbolicObject | None:
    spec = scenario.object(belief.truth) if belief.truth is not None and not belief.merged else None
    if spec is None:
        return None
    place = symbolic_place(belief.values["location"], belief.values["shelf_location"], scenario)
    return SymbolicObject(spec.kind, spec.colour, place, place in done_places)


def symbolic_demonstration(analysis: Any, scenario: Scenario, task: str) -> SymbolicDemonstration | None:
    """A usable demonstration's start scene and moved object as symbols (None when the moved
    object is not one perception told apart)."""
    done_places = _TARGET_PLACES[scenario.tasks[task].target]
    moved_id = analysis.start_belief.id
    scene, moved = [], None
    for belief in analysis.demonstration.start.beliefs:
        obj = _symbol(belief, scenario, done_places)
        if obj is None:
            continue
        if belief.id == moved_id:
            # The teacher moved it, so the task still needed it, wherever perception put it.
            moved, obj = len(scene), SymbolicObject(obj.kind, obj.colour, obj.place, False)
        scene.append(obj)
    return None if moved is None else SymbolicDemonstration(tuple(scene), moved)


def heldout_symbols(observed: HeldoutObjects, scenario: Scenario) -> list[SymbolicObject]:
    """The held-out objects perception saw, as symbols (done as the truth says)."""
    out = []
    for i, name in enumerate(observed.names):
        spec = scenario.object(name)
        place = symbolic_place(observed.values["location"][i], observed.values["shelf_location"][i], scenario)
        out.append(SymbolicObject(spec.kind, spec.colour, place, bool(observed.done[i])))
    return out


def measure_ideal(
    task: str,
    demonstrations: Sequence[Any],
    observed: HeldoutObjects,
    scenario: Scenario,
    *,
    config: GeneralisationConfig,
    bonuses: Sequence[float] = DEFAULT_BONUSES,
    learner: GoalLearner | None = None,
    salt: str = "",
) -> dict[str, Any]:
    """The ideal observer's held-out figures on one task, at each n, per likelihood and prior.

    Returns:
        {"n": [...], "demonstrations": usable, "in_family": bool, LIKELIHOOD: {bonus:
        {"score": [...], "criteria_precision": [...], "criteria_recall": [...]}}}, each a
        mean over the orderings (`measure_task`'s, for the same teacher set).
    """
    base = learner or GoalLearner()
    analyses = analyse_demonstrations(list(demonstrations), base.percepts, ambiguity_ratio=base.ambiguity_ratio)
    usable = DemonstrationTable.from_analyses(analyses, base.percepts).analyses
    symbols = [symbolic_demonstration(a, scenario, task) for a in usable]
    total = len(usable)
    row: dict[str, Any] = {"n": [], "demonstrations": total, "in_family": in_family(scenario.tasks[task])}
    if total == 0:
        return row
    seen = [o for d in symbols if d is not None for o in d.scene]
    heldout = heldout_symbols(observed, scenario)
    kinds = sorted({o.kind for o in scenario.objects})
    colours = sorted({o.colour for o in scenario.objects})
    orders = orderings(config, task, salt, total)
    ns = n_values(config, total)
    row["n"] = ns
    for likelihood in LIKELIHOODS:
        row[likelihood] = {}
        for bonus in bonuses:
            cells: dict[str, list[float | None]] = {"score": [], "criteria_precision": [], "criteria_recall": []}
            for n in ns:
                found = {k: [] for k in cells}
                for order in orders[:1] if n == total else orders:
                    demos = [symbols[i] for i in order[:n] if symbols[i] is not None]
                    if not demos:
                        continue
                    observer = IdealObserver(kinds, colours, likelihood=likelihood, any_bonus=bonus,
                                             outlier_share=base.outlier_share).fit(demos, seen)
                    figures = score_decisions(observed, observer.selects(heldout), observed.done.copy())
                    found["score"].append(heldout_score(figures))
                    for k in ("criteria_precision", "criteria_recall"):
                        found[k].append(figures[k])
                for k, values in found.items():
                    known = [v for v in values if v is not None]
                    cells[k].append(float(np.mean(known)) if known else None)
            row[likelihood][_key(bonus)] = cells
    return row


def _key(bonus: float) -> str:
    return f"{bonus:g}"


def run_ideal(
    scenario: Scenario,
    out: str | Path,
    *,
    teacher_sets: Mapping[str, TeacherSet],
    tasks: Sequence[str] | None = None,
    config: GeneralisationConfig = GeneralisationConfig(),
    bonuses: Sequence[float] = DEFAULT_BONUSES,
    learner: GoalLearner | None = None,
    cache_dir: str | Path | None = DEFAULT_CACHE,
    workers: int = 1,
    ray_address: str | None = None,
    progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Measure the ideal observer on every task and teacher set; write ideal.json into `out`."""
    began = time.perf_counter()
    say = progress or (lambda text: None)
    tasks = suite_tasks(scenario, tasks, teacher_sets)
    recorder = Recorder.for_scenario(scenario) if workers == 1 and ray_address is None else None
    observed = observe_tasks(scenario, tasks, config=config, recorder=recorder, workers=workers,
                             ray_address=ray_address, say=say)
    results: dict[str, Any] = {}
    for task in tasks:
        results[task] = {}
        for set_name, teachers in teacher_sets.items():
            dataset = record_dataset(scenario, task, seed=config.seed, teachers=teachers,
                                     per_teacher=config.per_teacher, recorder=recorder, cache_dir=cache_dir,
                                     workers=workers, ray_address=ray_address)
            row = measure_ideal(task, list(dataset.demonstrations), observed[task], scenario, config=config,
                                bonuses=bonuses, learner=learner, salt=set_name)
            results[task][set_name] = row
            if row["n"]:
                flat = row["size"][_key(0.0)]["score"] if _key(0.0) in row["size"] else []
                say(f"{task} {set_name}: n={row['n']} ideal (size, flat prior) "
                    + " ".join(f"{v:.2f}" for v in flat))
    document = {
        "protocol": {
            **suite_protocol(scenario, config, teacher_sets),
            "family": "kind (one or any) x colour (one or any) x source place (anywhere, shelf, table, "
                      "left or right side of the table); hE the truth",
            "likelihoods": list(LIKELIHOODS),
            "any_bonus": [float(b) for b in bonuses],
        },
        "tasks": results,
        "seconds": round(time.perf_counter() - began, 1),
    }
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    write_json_atomic(out / "ideal.json", document)
    return document


def ideal_table(document: dict[str, Any], n: int = 2) -> str:
    """The held-out scores at n demonstrations (the first n at or above it) as a markdown
    table: a row per task and teacher set, a column per likelihood and prior."""
    bonuses = [_key(b) for b in document["protocol"]["any_bonus"]]
    columns = [(lik, b) for lik in document["protocol"]["likelihoods"] for b in bonuses]
    head = " | ".join(f"{lik}, {b}" for lik, b in columns)
    lines = [f"| task | teachers | in family | {head} |", "|---|---|---|" + "---|" * len(columns)]
    worst = {c: 1.0 for c in columns}
    for task, by_set in document["tasks"].items():
        for name, row in by_set.items():
            at = next((i for i, m in enumerate(row["n"]) if m >= n), None)
            if at is None:
                continue
            cells = []
            for lik, b in columns:
                value = row[lik][b]["score"][at]
                cells.append("-" if value is None else f"{value:.2f}")
                if value is not None and row["in_family"]:
                    worst[(lik, b)] = min(worst[(lik, b)], value)
            lines.append(f"| {task} | {name} | {'yes' if row['in_family'] else 'no'} | {' | '.join(cells)} |")
    lines.append("| least, tasks in the family | | | " + " | ".join(f"{worst[c]:.2f}" for c in columns) + " |")
    return "\n".join(lines)
