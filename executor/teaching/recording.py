"""Recording demonstrations: simulated teachers, observed through the camera and perception.

One demonstration: a seeded random layout; the teacher picks an object (and, finding no free
spot for it in the target, first moves objects the task does not concern out of the target,
as people do); the robot observes W(tS) through the camera (its perception has the session's
calibration and nothing else of the scene); the teacher carries the object to its spot (set
down just above it, as a hand lets go) and physics lets it settle; the robot observes W(tE).
A layout that cannot be drawn loses that one demonstration, with the reason. What perception
cannot use (an object hidden or merged with a neighbour, no change
seen, a frame the camera lost) is dropped with the reason, as the paper's experimenters
dropped examples.

The camera carries the scenario's injected faults (`executor.world.camera.Camera`),
drawn from a generator of their own per teacher, so that a teacher's layouts and choices
are the same with and without them: a demonstration whose W(tS) or W(tE) frame is lost is
still demonstrated, then dropped.

Datasets are cached on disk by everything that determines them (scenario and teachers
files, task, seed, counts, recorder version), so a second run does not re-render. Processes
that want the same entry at once take turns under its lock (`T1-<key>.json.lock`): one
records it while the others wait, then reuse it. An entry is written atomically, so none is
ever read half written; one that cannot be read or is not what its name says (corrupt,
another format, another request) is recorded again, with a warning.
"""

import dataclasses
import hashlib
import json
import os
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.math import SpatialVelocity

from executor import PROJECT_ROOT
from executor.parallel import cached, run_jobs
from executor.teaching.teachers import (
    NothingToDemonstrate,
    TeacherProfile,
    TeacherSet,
    choose_object,
    choose_target,
    load_teachers,
    make_room,
)
from executor.world.camera import Camera, calibrate, make_perceiver, match_beliefs
from executor.world.diagram import World, build_world
from executor.world.layout import LayoutError, sample_layout
from executor.world.scenario import Scenario, scenario_from_yaml, scenario_to_yaml
from learning.demonstration import analyse_demonstration
from perception.calibration import Calibration
from perception.files import DataFormatError, remove_stale_temporaries
from perception.locking import FileLock, describe_holder, lock_path
from perception.percepts import BASE_PERCEPTS
from perception.state import Dataset, Demonstration, DroppedDemonstration, WorldState

# Bump when a change to recording changes the data it produces (invalidates caches).
RECORDER_VERSION = 1
DEFAULT_CACHE = Path(os.environ.get("GROUNDED_CACHE", PROJECT_ROOT / ".cache"))
# How high above its spot the teacher lets go of the object (m).
RELEASE_HEIGHT = 0.005
# Objects a teacher moves out of the target region, at most, to make room for a demonstration.
MAX_CLEARED = 4

Progress = Callable[[int, int, str], None]


@dataclasses.dataclass
class Recorder:
    """A built world and the camera's calibration, reused for many demonstrations."""

    world: World
    calibration: Calibration

    @classmethod
    def for_scenario(cls, scenario: Scenario, *, time_step: float | None = None) -> "Recorder":
        world = build_world(scenario, time_step=time_step)
        return cls(world, calibrate(world))

    def observe(self, context, perceiver, *, time: float = 0.0, camera: Camera | None = None) -> WorldState | None:
        """What the robot sees now, each belief tagged with the object it really is.

        Args:
            context, perceiver: the scene and the perception pipeline.
            time: the world state's time.
            camera: the camera with the scenario's faults (default: the renderer's exact
                frame, never lost).

        Returns:
            The world state; None when the camera lost the frame.
        """
        frame = self.world.render(context) if camera is None else camera.capture(context)
        if frame is None:
            return None
        rgb, depth = frame
        state = perceiver.perceive(rgb, depth, time=time)
        truths = {o.name: o.X_WO[:2, 3] for o in self.world.object_truths(context)}
        names = match_beliefs(state.beliefs, truths)
        return dataclasses.replace(
            state, beliefs=tuple(b.replace(truth=names.get(b.id)) for b in state.beliefs)
        )

    def demonstrate(
        self,
        task: str,
        teacher: TeacherProfile,
        rng: np.random.Generator,
        *,
        demo_id: str,
        satisfied_share: float,
        camera_rng: np.random.Generator | None = None,
    ) -> Demonstration | DroppedDemonstration:
        """One demonstration of `task` by `teacher`, as the robot observes it.

        Args:
            task, teacher: what is demonstrated, by whom.
            rng: the teacher's generator (layout and choices).
            demo_id, satisfied_share: the demonstration's id; the layout's share of
                qualifying objects in the target region already.
            camera_rng: the generator of the camera's injected faults (default: seeded by
                `demo_id`); unused without faults.
        """
        world, scenario = self.world, self.world.scenario

        def dropped(reason: str) -> DroppedDemonstration:
            return DroppedDemonstration(demo_id, reason, teacher=teacher.name, task=task)

        try:
            layout = sample_layout(scenario, rng, task=task, satisfied_share=satisfied_share)
        except LayoutError as err:
            # One scene that cannot be drawn is one demonstration lost, not the teacher's set.
            return dropped(f"the layout could not be drawn: {err}")
        context = world.create_context()
        world.apply_layout(context, layout)
        simulator = world.make_simulator(context)
        if camera_rng is None:
            camera_rng = np.random.default_rng([_stable_hash(demo_id), 1])
        camera = Camera(world, camera_rng)
        perceiver = make_perceiver(world, calibration=self.calibration)
        objects = world.object_truths(context)
        plant_context = world.plant.GetMyMutableContextFromRoot(context)

        def put(name: str, X: np.ndarray) -> None:
            X = X.copy()
            X[2, 3] += RELEASE_HEIGHT
            body = world.object_body(name)
            world.plant.SetFreeBodyPose(plant_context, body, RigidTransform(X))
            world.plant.SetFreeBodySpatialVelocity(plant_context, body, SpatialVelocity(np.zeros(3), np.zeros(3)))

        try:
            moved = choose_object(objects, task, scenario, layout.shelf, teacher, rng)
            others = [o for o in objects if o.name != moved.name]
            try:
                X_WO = choose_target(moved, others, task, scenario, layout.shelf, teacher, rng)
            except NothingToDemonstrate:
                # As a person would: with no free spot in the target, first move objects the
                # task does not concern out of it, then demonstrate in the scene as it is now.
                for name, spot in make_room(moved, objects, task, scenario, layout.shelf, teacher, rng,
                                            max_moves=MAX_CLEARED):
                    put(name, spot)
                if not world.settle(simulator, max_time=1.5).settled:
                    return dropped(f"the scene did not come to rest after {teacher.name} cleared the target")
                objects = world.object_truths(context)
                moved = next(o for o in objects if o.name == moved.name)
                others = [o for o in objects if o.name != moved.name]
                X_WO = choose_target(moved, others, task, scenario, layout.shelf, teacher, rng)
        except NothingToDemonstrate as err:
            return dropped(str(err))
        # W(tS) is the scene the teacher demonstrates in: after any clearing.
        start = self.observe(context, perceiver, time=context.get_time(), camera=camera)
        put(moved.name, X_WO)
        settled = world.settle(simulator, max_time=1.5)
        if not settled.settled:
            return dropped(f"the scene did not come to rest after {teacher.name} set {moved.name} down")
        end = self.observe(context, perceiver, time=context.get_time(), camera=camera)
        lost = [which for which, state in (("the start state W(tS)", start), ("the end state W(tE)", end))
                if state is None]
        if lost:
            return dropped(f"the camera lost the frame of {' and of '.join(lost)}")
        demo = Demonstration(start, end, teacher=teacher.name, task=task, id=demo_id)
        analysis = analyse_demonstration(demo)
        if not analysis.accepted:
            return dropped(analysis.reason)
        problems = _perception_problems(start, analysis.start_belief.id, "start") + _perception_problems(
            end, analysis.end_belief.id, "end"
        )
        if problems:
            return dropped("; ".join(problems))
        if analysis.start_belief.truth != moved.name:
            return dropped(
                f"perception saw {analysis.start_belief.truth or 'an unknown object'} change, but "
                f"{teacher.name} moved {moved.name}"
            )
        return demo


def _perception_problems(state: WorldState, belief_id: str, which: str) -> list[str]:
    """What perception flagged about the whole frame or about the changed belief: the
    problems that make a demonstration unusable (others' issues do not matter)."""
    return [
        f"{which}: {issue}"
        for issue in state.issues
        if issue.startswith(f"belief {belief_id} ") or not issue.startswith("belief ")
    ]


# The code and models whose changes change recorded data: a cached dataset is used only
# when none of them changed since it was recorded.
_SOURCES = (
    "perception/*.py",
    "executor/teaching/recording.py",
    "executor/teaching/teachers.py",
    # The whole world room: the scenario, tasks, layouts, the Drake diagram, the camera.
    "executor/world/*.py",
    "models/**/*.sdf",
)


def _sources_digest() -> str:
    digest = hashlib.sha256()
    for pattern in _SOURCES:
        for path in sorted(PROJECT_ROOT.glob(pattern)):
            digest.update(path.relative_to(PROJECT_ROOT).as_posix().encode())
            digest.update(path.read_bytes())
    return digest.hexdigest()


def dataset_key(
    scenario: Scenario, teachers: TeacherSet, task: str, seed: int, names: Sequence[str], per_teacher: int
) -> str:
    """A digest of everything that determines a recorded dataset: the scenario, the
    teachers, the request and the code and models that record it."""
    parts = {
        "recorder": RECORDER_VERSION,
        "sources": _sources_digest(),
        "scenario": repr(scenario),
        "teachers": repr(teachers),
        "task": task,
        "seed": seed,
        "names": list(names),
        "per_teacher": per_teacher,
    }
    return hashlib.sha256(json.dumps(parts, sort_keys=True, default=str).encode()).hexdigest()[:20]


def record_dataset(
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
    workers: int = 1,
    ray_address: str | None = None,
) -> Dataset:
    """Demonstrations of `task` by simulated teachers, observed through the camera.

    Args:
        scenario: the world.
        task: the task (a key of `scenario.tasks`).
        seed: seeds the layouts and the teachers' choices (the same seed gives the same
            dataset).
        teachers: the teacher profiles (default: scenarios/teachers.yaml).
        teacher_names: which of them demonstrate (default: all).
        per_teacher: demonstrations each (default: the profiles' demonstrations_per_task).
        recorder: a built world to reuse (default: built when needed).
        cache_dir: where recorded datasets are kept (None: no cache).
        progress: called as progress(done, total, message) after each demonstration.
        workers, ray_address: record the teachers in parallel local processes or on a Ray
            cluster (see `executor.parallel.run_jobs`); the dataset is the same.

    Returns:
        The usable demonstrations, with the dropped ones and their reasons.
    """
    if task not in scenario.tasks:
        raise ValueError(f"unknown task {task!r}; the scenario's tasks are {sorted(scenario.tasks)}")
    teachers = teachers or load_teachers()
    names = list(teacher_names) if teacher_names is not None else [t.name for t in teachers.teachers]
    profiles = {t.name: t for t in teachers.teachers}
    unknown = [n for n in names if n not in profiles]
    if unknown:
        raise ValueError(f"unknown teachers {unknown}; the teachers are {sorted(profiles)}")
    n = teachers.demonstrations_per_task if per_teacher is None else per_teacher
    if n < 1:
        raise ValueError(f"per_teacher={n!r} must be >= 1")
    key = dataset_key(scenario, teachers, task, seed, names, n)
    request = {"recorder_version": RECORDER_VERSION, "task": task, "seed": seed, "teachers": names, "per_teacher": n}

    def record() -> Dataset:
        return _record(scenario, task, seed, teachers, names, profiles, n, recorder, progress, workers, ray_address)

    if cache_dir is None:
        return record()
    cached = Path(cache_dir) / "datasets" / f"{task}-{key}.json"
    if cached.is_file():
        found, _ = _load_entry(cached, request)
        if found is not None:
            return found
    lock = FileLock(
        lock_path(cached),
        why="it records the same dataset, which this run then reuses",
        stale_note="the entry is whole or absent (entries are written atomically)",
    )
    lock.acquire()
    try:
        found, problem = _load_entry(cached, request) if cached.is_file() else (None, None)
        if found is not None:
            # It was not there a moment ago: the holder this process waited for recorded it.
            print(f"reusing {cached}, recorded meanwhile by {describe_holder(lock.waited_for)}",
                  file=sys.stderr, flush=True)
            return found
        if problem is not None:
            print(f"warning: the cached dataset {problem}; recording it again", file=sys.stderr, flush=True)
        lock.update_record(recording=str(cached))
        dataset = record()
        dataset.save(cached)
        # Writers of the entry hold its lock, so other temporary files are killed writers'.
        remove_stale_temporaries(cached)
    finally:
        # The cache keeps only its entries; a killed recorder's lock file stays, and the
        # next one says it took over.
        lock.release(remove=True)
    return dataset


def _load_entry(path: Path, request: dict) -> tuple[Dataset | None, str | None]:
    """A cache entry, or None and why it cannot be used (corrupt, another format, or
    recorded for another request than its name says)."""
    try:
        dataset = Dataset.load(path)
    except DataFormatError as err:
        return None, str(err)
    if dataset.percepts != BASE_PERCEPTS:
        return None, f"{path}: percepts: recorded with another percept set than this program's"
    for field, wanted in request.items():
        if dataset.meta.get(field) != wanted:
            return None, f"{path}: meta.{field}: {dataset.meta.get(field)!r}, where this request has {wanted!r}"
    return dataset, None


def _record(
    scenario: Scenario,
    task: str,
    seed: int,
    teachers: TeacherSet,
    names: list[str],
    profiles: dict[str, TeacherProfile],
    n: int,
    recorder: Recorder | None,
    progress: Progress | None,
    workers: int,
    ray_address: str | None,
) -> Dataset:
    """Record the dataset `record_dataset` describes (no cache)."""
    demos: list[Demonstration] = []
    dropped: list[DroppedDemonstration] = []
    if workers == 1 and ray_address is None:
        recorder = recorder or Recorder.for_scenario(scenario)
        for t, name in enumerate(names):
            done = t * n

            def step(k: int, demo_id: str, done: int = done) -> None:
                if progress is not None:
                    progress(done + k, len(names) * n, demo_id)

            for result in _record_teacher(recorder, profiles[name], task, seed, n, teachers.satisfied_share, step):
                (demos if isinstance(result, Demonstration) else dropped).append(result)
    else:
        text = scenario_to_yaml(scenario)
        jobs = [(text, profiles[name], task, seed, n, teachers.satisfied_share) for name in names]
        per_teacher_docs = run_jobs(
            _record_teacher_job, jobs, workers=workers, ray_address=ray_address,
            progress=None if progress is None else (lambda d, total: progress(d * n, total * n, f"{d} of {total} teachers")),
        )
        for docs in per_teacher_docs:
            for kind, doc in docs:
                if kind == "demonstration":
                    demos.append(Demonstration.from_json(doc, BASE_PERCEPTS))
                else:
                    dropped.append(DroppedDemonstration(**doc))
    dataset = Dataset(
        tuple(demos),
        dropped=tuple(dropped),
        meta={
            "generator": "grounded-goals simulated teachers",
            "recorder_version": RECORDER_VERSION,
            "scenario": scenario.name,
            "task": task,
            "seed": seed,
            "teachers": names,
            "per_teacher": n,
        },
    )
    return dataset


def _record_teacher(
    recorder: Recorder,
    profile: TeacherProfile,
    task: str,
    seed: int,
    n: int,
    satisfied_share: float,
    step: Callable[[int, str], None] | None = None,
) -> list[Demonstration | DroppedDemonstration]:
    """One teacher's n demonstrations of a task."""
    # One generator per (task, teacher): a teacher's demonstrations do not depend on which
    # other teachers take part, nor on where they were recorded.
    rng = np.random.default_rng([seed, _task_number(task), _stable_hash(profile.name)])
    # The camera's injected faults draw from a stream of their own.
    camera_rng = np.random.default_rng([seed, _task_number(task), _stable_hash(profile.name), 1])
    results = []
    for k in range(n):
        demo_id = f"{task}-{profile.name}-{k + 1}"
        results.append(recorder.demonstrate(task, profile, rng, demo_id=demo_id, satisfied_share=satisfied_share,
                                            camera_rng=camera_rng))
        if step is not None:
            step(k + 1, demo_id)
    return results


def _record_teacher_job(
    scenario_yaml: str, profile: TeacherProfile, task: str, seed: int, n: int, satisfied_share: float
) -> list[tuple[str, dict]]:
    """`_record_teacher` in a worker process, on a world built once per process; the
    results as JSON documents (world states hold read-only mappings, which do not pickle)."""
    recorder = cached(("recorder", scenario_yaml), lambda: Recorder.for_scenario(scenario_from_yaml(scenario_yaml)))
    out = []
    for result in _record_teacher(recorder, profile, task, seed, n, satisfied_share):
        if isinstance(result, Demonstration):
            out.append(("demonstration", result.to_json()))
        else:
            out.append(("dropped", dataclasses.asdict(result)))
    return out


def _task_number(task: str) -> int:
    return _stable_hash(task)


def _stable_hash(text: str) -> int:
    return int(hashlib.sha256(text.encode()).hexdigest()[:8], 16)
