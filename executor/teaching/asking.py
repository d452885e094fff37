"""The robot asks: fresh scenes to ask in, the pool of questions, and who answers them.

The learning side (which question, what an answer changes) is `learning.questions`. Here:

- `observe_question_scene`: a fresh random scene of the task, seen through the camera
  (layouts drawn from a stream of their own, `QUESTION_SEED_OFFSET`, apart from the
  demonstrations', the held-out scenes' and the execution scenes').
- `question_pool`: a label query on every object perception saw whole, placement queries
  at spots drawn over the union of hE's candidate regions (for an object the goal selects),
  and the feature queries.
- Who answers: `SimulatedTeacher` from the task's true predicate (wrong with a set
  probability), `TerminalAnswerer` a person at the terminal (the scene rendered with the
  object and spot marked, written next to the question; y / n / skip), `ReplayAnswerer`
  the answers of a file, so that a run is reproducible.
- `ask_questions`: up to N questions, each in a scene of its own.
"""

import dataclasses
import io
import math
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Protocol, TextIO

import numpy as np
import numpy.typing as npt

from executor.teaching.labels import label_concepts
from executor.teaching.recording import (
    DEFAULT_CACHE,
    Progress,
    Recorder,
    record_dataset,
)
from executor.teaching.teachers import TeacherSet
from executor.teaching.teaching import TeachResult, _relabel
from executor.world.camera import make_perceiver
from executor.world.layout import LayoutError, sample_layout
from executor.world.scenario import Scenario, TaskSpec
from executor.world.tasks import (
    ObjectTruth,
    ShelfPose,
    in_task,
    polygon_signed_distance,
    qualifies,
    satisfies,
    shelf_polygon,
    true_region,
)
from learning.concepts import ConceptLibrary
from learning.goal import CRITERION, EXPECTATION
from learning.learner import GoalLearner
from learning.metrics import coverage
from learning.questions import (
    DONE,
    FEATURE,
    LABEL,
    NO,
    PLACEMENT,
    REPLIES,
    SKIP,
    YES,
    AskingLearner,
    Exchange,
    Question,
    read_replies,
)
from perception.camera import CameraModel
from perception.files import (
    DataFormatError,
    read_json,
    write_bytes_atomic,
    write_text_atomic,
)
from perception.state import Belief, Dataset, WorldState

# Question scene k of a task is laid out from the generator [seed + QUESTION_SEED_OFFSET,
# task, k]: scenes no demonstration, held-out scene (seed + 1000) or execution scene
# (seed + 5000 + k) uses.
QUESTION_SEED_OFFSET = 3000
# The share of the task's objects already done in a question scene (as in held-out scenes).
QUESTION_SATISFIED_SHARE = 0.5
# Placement spots asked about per scene, and how far inside the table's edge they lie (m).
DEFAULT_PLACEMENTS = 8
SPOT_MARGIN = 0.03
# Which base percepts each feature of the true predicate decides (the rest never matter
# to it): the kinds decide the shape, the colours the hue; where an object starts and ends
# always matters.
_KIND_PERCEPTS = ("width", "height", "corners", "area")
_COLOUR_PERCEPTS = ("hue",)
_PLACE_PERCEPTS = ("location", "shelf_location")


@dataclasses.dataclass(frozen=True, eq=False)
class QuestionScene:
    """A fresh scene the robot asks in.

    Attributes:
        index: which of the task's question scenes (its generator's last number).
        state: what the robot saw (each belief tagged with the object it really is).
        truths: the objects as the simulator knows them.
        shelf: the shelf's true pose.
        rgb: the camera's image (kept only when asked for: a person looks at it).
        camera: the camera model (to mark spots in the image).
    """

    index: int
    state: WorldState
    truths: tuple[ObjectTruth, ...]
    shelf: ShelfPose
    rgb: npt.NDArray[np.uint8] | None = None
    camera: CameraModel | None = None

    def truth(self, name: str | None) -> ObjectTruth | None:
        return next((t for t in self.truths if t.name == name), None)


def question_rng(seed: int, task: str, index: int) -> np.random.Generator:
    """The generator of question scene `index` of `task`."""
    return np.random.default_rng([seed + QUESTION_SEED_OFFSET, sum(map(ord, task)), index])


def observe_question_scene(
    recorder: Recorder, task: str, *, seed: int, index: int, keep_image: bool = False
) -> QuestionScene | None:
    """Lay out and perceive question scene `index` of `task`; None when its layout cannot
    be drawn, or the camera found nothing."""
    world, scenario = recorder.world, recorder.world.scenario
    try:
        layout = sample_layout(scenario, question_rng(seed, task, index), task=task,
                               satisfied_share=QUESTION_SATISFIED_SHARE)
    except LayoutError:
        return None
    context = world.create_context()
    world.apply_layout(context, layout)
    perceiver = make_perceiver(world, calibration=recorder.calibration)
    state = recorder.observe(context, perceiver)
    if state is None or not state.beliefs:
        return None
    rgb = world.render(context)[0] if keep_image else None
    return QuestionScene(index, state, tuple(world.object_truths(context)), layout.shelf, rgb,
                         world.camera_model() if keep_image else None)


def _describe(belief: Belief) -> str:
    return belief.id if belief.truth is None else f"{belief.id} ({belief.truth.replace('_', ' ')})"


def _usable(belief: Belief, percepts: Sequence[str]) -> bool:
    return not belief.merged and all(p in belief.values for p in percepts)


def question_pool(
    asker: AskingLearner,
    scene: QuestionScene,
    scenario: Scenario,
    rng: np.random.Generator,
    *,
    placements: int = DEFAULT_PLACEMENTS,
) -> list[Question]:
    """The questions the robot can ask in `scene`: a label query per object seen whole,
    `placements` placement queries, and the feature queries.

    Placement spots are drawn over the union of hE's candidate regions on `location` (a
    candidate region, then a point inside its box, uniformly), kept `SPOT_MARGIN` inside the
    table top; they are asked about the first object the goal selects (any object when it
    selects none), with its other percepts as they are."""
    percepts = [s.percept for s in asker.space_.slots]
    beliefs = [b for b in scene.state.beliefs if _usable(b, percepts)]
    pool = [Question(LABEL, b.id, values=dict(b.values), label=_describe(b)) for b in beliefs]
    regions = asker.expectation_regions("location")
    if beliefs and regions and placements > 0:
        selected = asker.goal_.criteria_members({p: np.asarray([b.values[p] for b in beliefs]) for p in percepts})
        if asker.goal_.expectations:
            selected &= ~asker.goal_.expectation_members(
                {p: np.asarray([b.values[p] for b in beliefs]) for p in percepts})
        obj = beliefs[int(np.flatnonzero(selected)[0])] if selected.any() else beliefs[0]
        values = {p: np.asarray(v) for p, v in obj.values.items()}
        shelf = scene.state.landmarks.get("shelf")
        for spot in _spots(regions, scenario, rng, placements):
            end = {p: values[p] for p in values}
            end["location"] = spot
            if "shelf_location" in end and shelf is not None:
                end["shelf_location"] = _to_shelf(spot, shelf)
            kept = {s.percept: end[s.percept] for s in asker.space_.slots if s.role == EXPECTATION and s.percept in end}
            pool.append(Question(PLACEMENT, obj.id, role=EXPECTATION, values=kept, label=_describe(obj),
                                 spot=(float(spot[0]), float(spot[1]))))
    pool += asker.feature_questions()
    return pool


def _to_shelf(p: npt.ArrayLike, shelf: Sequence[float]) -> npt.NDArray[np.float64]:
    """A point of the table plane in the shelf's frame, as perception computes shelf_location."""
    sx, sy, yaw = shelf
    dx, dy = float(p[0]) - sx, float(p[1]) - sy
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([c * dx + s * dy, -s * dx + c * dy])


def _spots(regions, scenario: Scenario, rng: np.random.Generator, count: int) -> list[npt.NDArray[np.float64]]:
    """Points drawn uniformly from the union of the regions' boxes (each region as likely),
    on the table top."""
    (cx, cy), (sx, sy) = scenario.table.center_xy, scenario.table.size
    lo = np.array([cx - sx / 2 + SPOT_MARGIN, cy - sy / 2 + SPOT_MARGIN])
    hi = np.array([cx + sx / 2 - SPOT_MARGIN, cy + sy / 2 - SPOT_MARGIN])
    models = [m for m, _ in regions]
    out: list[npt.NDArray[np.float64]] = []
    for _ in range(count * 50):
        if len(out) >= count:
            break
        model = models[int(rng.integers(len(models)))]
        u = rng.uniform(-1.0, 1.0, len(model.tau_))
        p = model.mean_ + (u * model.tau_) @ model.components_
        if np.all(p >= lo) and np.all(p <= hi):
            out.append(p)
    return out


# --- Who answers.


class Answerer(Protocol):
    """Answers a question asked in a scene: "yes", "no", "done" (a label query's object is
    already in place), "skip", or None to stop asking."""

    name: str

    def answer(self, question: Question, scene: QuestionScene) -> str | None: ...


def true_answer(question: Question, scene: QuestionScene, scenario: Scenario, task: str) -> str:
    """The task's true predicate's answer.

    Label: yes when the object is in the task (it qualifies and lies at the source) and not
    done; "done" when it qualifies and already rests in the target; no otherwise.
    Placement: the spot lies in the task's target region. Feature: the criteria's shape
    matters when the task names kinds, the colour when it names colours, where an object is
    unless every object not yet in the target lies at the source (`_source_matters`); of
    the expectations, only where it ends. An object perception saw but that is no one object
    (no truth) gets "skip".
    """
    spec = scenario.tasks[task]
    if question.kind == LABEL:
        belief = next((b for b in scene.state.beliefs if b.id == question.subject), None)
        obj = scene.truth(belief.truth if belief else None)
        if obj is None:
            return SKIP
        if satisfies(obj, spec, scenario, scene.shelf):
            return DONE if qualifies(obj, spec) else NO
        return YES if in_task(obj, spec, scenario, scene.shelf) else NO
    if question.kind == PLACEMENT:
        assert question.spot is not None
        return YES if bool(true_region(spec, scenario, scene.shelf).contains(np.asarray(question.spot))) else NO
    percepts = set(question.percepts)
    if question.role == CRITERION:
        matters = (bool(spec.kinds) and bool(percepts & set(_KIND_PERCEPTS))) or (
            bool(spec.colours) and bool(percepts & set(_COLOUR_PERCEPTS))) or (
            _source_matters(spec) and bool(percepts & set(_PLACE_PERCEPTS)))
    else:
        matters = bool(percepts & set(_PLACE_PERCEPTS))
    return YES if matters else NO


def _source_matters(spec: TaskSpec) -> bool:
    """Whether where an object starts decides if it is to be moved: not when every object
    not yet in the target lies at the source (from the table to the shelf: what is not on
    the shelf is on the table, and what is on it is done)."""
    return not (spec.source == "table" and spec.target == "shelf_top")


@dataclasses.dataclass
class SimulatedTeacher:
    """Answers from the task's true predicate, wrongly (yes for no or done, no for yes) with
    probability `wrong_answer_rate`, drawn from `seed`."""

    scenario: Scenario
    task: str
    wrong_answer_rate: float = 0.0
    seed: int = 0
    name: str = "teacher"

    def __post_init__(self) -> None:
        if not (isinstance(self.wrong_answer_rate, (int, float)) and 0.0 <= self.wrong_answer_rate < 0.5):
            raise ValueError(f"wrong_answer_rate={self.wrong_answer_rate!r} must be a number in [0, 0.5)")
        self._rng = np.random.default_rng([self.seed, QUESTION_SEED_OFFSET, sum(map(ord, self.task)), 1])
        self.wrong = 0

    def answer(self, question: Question, scene: QuestionScene) -> str:
        reply = true_answer(question, scene, self.scenario, self.task)
        # One draw per question, whatever the reply, so that the wrong ones are the same
        # whichever questions came before.
        wrong = self._rng.random() < self.wrong_answer_rate
        if wrong and reply in (YES, NO, DONE):
            self.wrong += 1
            return NO if reply == YES else YES
        return reply


class TerminalAnswerer:
    """A person at the terminal: each question printed with the image of its scene (the
    object and spot marked) written next to it, answered y / n / skip, or "done" to "should
    this one be moved too?" when it is one of them and already where it must be. The end of
    input stops the asking."""

    name = "terminal"

    def __init__(self, scenario: Scenario, image_dir: str | os.PathLike, *, stdin: TextIO | None = None,
                 stdout: TextIO | None = None) -> None:
        self.scenario = scenario
        self.image_dir = Path(image_dir)
        self.stdin = stdin if stdin is not None else sys.stdin
        self.stdout = stdout if stdout is not None else sys.stdout
        self.asked = 0

    def answer(self, question: Question, scene: QuestionScene) -> str | None:
        self.asked += 1
        image = self.image_dir / f"question_{self.asked}.png"
        if scene.rgb is not None:
            draw_question(scene, question, image, self.scenario)
            where = f" (see {image})"
        else:
            where = ""
        self.stdout.write(f"\nQ{self.asked}. {question.text}{where}\n")
        words = ("y", "n", "done", "skip") if question.kind == LABEL else ("y", "n", "skip")
        while True:
            self.stdout.write(f"  answer [{'/'.join(words)}]: ")
            self.stdout.flush()
            line = self.stdin.readline()
            if not line:
                self.stdout.write("\n  (end of input: no more questions)\n")
                return None
            reply = _parse_reply(line)
            if reply == DONE and question.kind != LABEL:
                self.stdout.write("  'done' answers 'should this one be moved too?': type y, n or skip\n")
            elif reply is not None:
                return reply
            else:
                self.stdout.write(f"  {line.strip()!r} is not an answer: type {', '.join(words[:-1])} or {words[-1]}\n")


def _parse_reply(text: str) -> str | None:
    word = text.strip().lower()
    return {"y": YES, "yes": YES, "n": NO, "no": NO, "d": DONE, "done": DONE, "s": SKIP, "skip": SKIP,
            "": None}.get(word)


class AskingError(ValueError):
    """Asking cannot go on as told (bad input: an empty library, a replay that does not fit)."""


class ReplayMismatch(AskingError):
    """A replayed answer belongs to another question than the one asked."""


class ReplayAnswerer:
    """The answers of a file (written by `grounded teach --ask`: answers_T.json, or the goal
    file), replayed in order; each must be for the question now asked (the same scenes and
    seed ask the same questions). The file running out stops the asking."""

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = Path(path)
        data = read_json(self.path, what="answers")
        if isinstance(data, dict) and "answers" not in data and "questions" in data:
            data = {"answers": data["questions"]}
        try:
            self.replies = read_replies(data)
        except DataFormatError as err:
            raise err.with_path(self.path) from None
        self.name = f"replay of {self.path}"
        self.used = 0

    def answer(self, question: Question, scene: QuestionScene) -> str | None:
        if self.used >= len(self.replies):
            return None
        entry = self.replies[self.used]
        self.used += 1
        if entry["key"] != question.key():
            raise ReplayMismatch(
                f"{self.path}: answer {self.used} is for {entry['key']}, but this run asks {question.key()} "
                f"({question.text!r}); replay with the seed, scenario, demonstrations and library it was "
                "recorded with"
            )
        return entry["reply"]


# --- The image next to a question.


def draw_question(scene: QuestionScene, question: Question, path: str | os.PathLike, scenario: Scenario) -> Path:
    """The scene's image with the question's object circled (and a placement's spot
    crossed), the question as its title."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    assert scene.rgb is not None
    fig, ax = plt.subplots(figsize=(6.4, 5.2))
    ax.imshow(scene.rgb)
    belief = next((b for b in scene.state.beliefs if b.id == question.subject), None)
    if question.kind != FEATURE and belief is not None and belief.centroid_px is not None:
        u, v = belief.centroid_px
        ax.add_patch(plt.Circle((u, v), 38, fill=False, color="yellow", linewidth=2.5))
        ax.annotate(belief.id, (u, v - 44), color="yellow", ha="center", fontsize=12, weight="bold")
    if question.kind == PLACEMENT and question.spot is not None and scene.camera is not None:
        z = _surface_z(scenario, scene, question.spot)
        u, v = scene.camera.project(np.array([question.spot[0], question.spot[1], z]))
        ax.plot([u], [v], marker="x", markersize=18, mew=4, color="cyan")
        ax.annotate("here", (u + 14, v), color="cyan", fontsize=12, weight="bold")
    ax.set_title(question.text, fontsize=10)
    ax.axis("off")
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=100, bbox_inches="tight")
    plt.close(fig)
    return write_bytes_atomic(path, buffer.getvalue())


def _surface_z(scenario: Scenario, scene: QuestionScene, spot: tuple[float, float]) -> float:
    """The height of what an object at `spot` would rest on: the shelf top over the shelf,
    else the table top."""
    over_shelf = polygon_signed_distance(shelf_polygon(scenario, scene.shelf), np.asarray(spot))[0] > 0
    return float(scenario.shelf_z() if over_shelf else scenario.table.top_z)


# --- Asking.


@dataclasses.dataclass(frozen=True)
class AskingRun:
    """What `ask_questions` did.

    Attributes:
        exchanges: the questions asked, with their answers and what each changed.
        stopped: why it stopped ("budget", "no question gains enough", "no answer", "no scene").
        scenes: the question scenes used (their indices).
    """

    exchanges: tuple[Exchange, ...]
    stopped: str
    scenes: tuple[int, ...]


def ask_questions(
    asker: AskingLearner,
    recorder: Recorder,
    task: str,
    answerer: Answerer,
    *,
    count: int,
    seed: int = 0,
    placements: int = DEFAULT_PLACEMENTS,
    keep_images: bool = False,
    scene_attempts: int = 3,
) -> AskingRun:
    """Ask up to `count` questions (and at most the asker's budget), each in a fresh scene
    of its own, learning from every answer (`asker` is updated in place)."""
    scenario = recorder.world.scenario
    used: list[int] = []
    index = 0
    stopped = "budget"
    for _ in range(count):
        scene = None
        for _ in range(scene_attempts):
            scene = observe_question_scene(recorder, task, seed=seed, index=index, keep_image=keep_images)
            index += 1
            if scene is not None:
                break
        if scene is None:
            stopped = "no scene could be drawn"
            break
        used.append(scene.index)
        rng = np.random.default_rng([seed + QUESTION_SEED_OFFSET, sum(map(ord, task)), scene.index, 2])
        pool = question_pool(asker, scene, scenario, rng, placements=placements)
        chosen = asker.next_question(pool)
        if chosen is None:
            stopped = ("budget" if len(asker.exchanges_) >= asker.budget
                       else f"no question gains more than {asker.min_gain} nats")
            break
        reply = answerer.answer(chosen.question, scene)
        if reply is None:
            stopped = "no more answers"
            break
        if reply not in REPLIES:
            raise ValueError(f"{answerer.name} answered {reply!r}; an answer is one of {REPLIES}")
        asker.tell(chosen, reply, by=answerer.name)
    return AskingRun(tuple(asker.exchanges_), stopped, tuple(used))


# --- `grounded teach --ask N`.


def teach_asking(
    task: str,
    *,
    scenario: Scenario,
    library: ConceptLibrary,
    answerer: Answerer,
    count: int,
    seed: int = 0,
    dataset: Dataset | None = None,
    teachers: TeacherSet | None = None,
    teacher_names: Sequence[str] | None = None,
    per_teacher: int | None = None,
    recorder: Recorder | None = None,
    cache_dir: str | os.PathLike | None = DEFAULT_CACHE,
    keep_images: bool = False,
    progress: Progress | None = None,
) -> tuple[TeachResult, AskingRun]:
    """Teach `task` as `teach_task` does, asking up to `count` questions between learning
    from the demonstrations and grounding: the goal grounded is the one the answers made.

    Raises:
        AskingError: the library is empty (there is nothing to ask about), or a replayed answer
            is for another question.
        NoUsableDemonstrationsError, DataFormatError: as `teach_task`.
    """
    if len(library) == 0:
        raise AskingError("the library holds no concepts: teach the tasks it should know first (with --no-transfer), "
                         "then ask")
    recorder = recorder or Recorder.for_scenario(scenario)
    if dataset is None:
        dataset = record_dataset(scenario, task, seed=seed, teachers=teachers, teacher_names=teacher_names,
                                 per_teacher=per_teacher, recorder=recorder, cache_dir=cache_dir, progress=progress)
    demos = [d for d in dataset.demonstrations if not d.task or d.task == task]
    if dataset.demonstrations and not demos:
        others = sorted({d.task for d in dataset.demonstrations})
        raise DataFormatError("demonstrations[].task", f"no demonstration is of task {task!r}, only of "
                              f"{', '.join(map(repr, others))}")
    asker = AskingLearner(GoalLearner(percepts=dataset.percepts, library=library), budget=count).fit(demos, task=task)
    run = ask_questions(asker, recorder, task, answerer, count=count, seed=seed, keep_images=keep_images)
    fitted = asker.learner_
    # The learner's goal and choices become the asked ones, then are grounded as teach_task
    # grounds them.
    fitted.goal_, fitted.selections_ = asker.goal_, asker.selections_
    fit_coverage = coverage(fitted.goal_, fitted.analyses_, learner=fitted)
    new = fitted.ground(library)
    label_concepts(new, scenario, dataset)
    fitted.goal_ = dataclasses.replace(
        fitted.goal_,
        criteria=tuple(_relabel(t, library) for t in fitted.goal_.criteria),
        expectations=tuple(_relabel(t, library) for t in fitted.goal_.expectations),
    )
    return TeachResult(task, fitted.goal_, fitted, dataset, tuple(new), fit_coverage), run


ANSWERS_FORMAT = "grounded-goals.answers"


def write_questions(result: TeachResult, run: AskingRun, out: str | os.PathLike) -> dict[str, Path]:
    """Record the answers: in the goal file (as its provenance, "questions"), in
    answers_T.json (what `--answer replay` reads) and in the summary."""
    from perception.files import write_json_atomic

    out = Path(out)
    provenance = [e.to_json() for e in run.exchanges]
    goal_path = out / f"goal_{result.task}.json"
    result.goal.save(
        goal_path,
        selections=[s.to_json() for s in result.learner.selections_],
        rejected=[{"id": a.demo_id, "reason": a.reason} for a in result.learner.rejected_],
        coverage=result.coverage,
        questions=provenance,
    )
    answers_path = write_json_atomic(out / f"answers_{result.task}.json",
                                     {"format": ANSWERS_FORMAT, "version": 1, "task": result.task,
                                      "stopped": run.stopped, "scenes": list(run.scenes), "answers": provenance})
    summary = out / f"summary_{result.task}.txt"
    text = summary.read_text() if summary.exists() else ""
    lines = [f"  questions ({len(run.exchanges)} asked; stopped: {run.stopped}):", *questions_lines(run.exchanges)]
    write_text_atomic(summary, text + "\n".join(lines) + "\n")
    return {"goal": goal_path, "answers": answers_path, "summary": summary}


def questions_lines(exchanges: Sequence[Exchange]) -> list[str]:
    """Each question, its answer and what it changed, for people."""
    lines = []
    for i, e in enumerate(exchanges, 1):
        q = e.question
        lines.append(f"    Q{i} ({q.describe}): {q.question.text}")
        lines.append(f"        {e.by}: {e.reply}")
        lines += [f"        changed {c.describe}" for c in e.changes] or ["        changed no choice"]
    return lines
