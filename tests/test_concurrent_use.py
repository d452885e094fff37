"""Concurrent use: several `grounded` processes at once on one library, one dataset cache
entry, one --out folder; and writers killed in the middle of writing.

The processes are real (`python -m executor.cli ...`); what makes them meet is either
starting them together or, where the test needs them to meet at a given point, the test
holding a lock itself, or the tests-only hook GROUNDED_TEST_PAUSE_WRITE that pauses a
writer in the middle of writing a named file. Waits have generous limits that only turn a
hang into a failure; nothing asserts how long anything takes.
"""

import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from executor import PROJECT_ROOT
from executor.cli import main
from executor.teaching.recording import Recorder, dataset_key, record_dataset
from executor.teaching.teachers import load_teachers
from executor.world.scenario import SCENARIOS_DIR, load_scenario
from learning import ConceptLibrary
from learning.concepts import library_lock
from learning.synthetic import make_demonstrations
from perception.files import TEST_PAUSE_ENV, write_json_atomic
from perception.locking import FileLock, lock_path, read_record
from perception.state import Dataset

SMALL = SCENARIOS_DIR / "test_small.scenario.yaml"
TASKS = ("T1", "T2", "T3", "T4")
TEACHER = "ann"
DEMOS = 2
# Only a guard against a hang: a process that has not got there in this long never will.
PATIENCE_S = 180.0


@pytest.fixture(scope="module")
def cache(tmp_path_factory) -> Path:
    """A dataset cache holding T1-T4 of the small scenario (one teacher, two demonstrations),
    so that the teach processes below only learn."""
    folder = tmp_path_factory.mktemp("cache")
    scenario = load_scenario(SMALL)
    recorder = Recorder.for_scenario(scenario)
    for task in TASKS:
        record_dataset(scenario, task, teacher_names=[TEACHER], per_teacher=DEMOS, recorder=recorder, cache_dir=folder)
    return folder


class Run:
    """A `grounded` command running in a process of its own, its output in files."""

    def __init__(self, folder: Path, name: str, argv: list[str], env: dict[str, str] | None = None) -> None:
        self.stdout_path = folder / f"{name}.out"
        self.stderr_path = folder / f"{name}.err"
        environment = {**os.environ, **(env or {})}
        environment["PYTHONPATH"] = os.pathsep.join(filter(None, [str(PROJECT_ROOT), os.environ.get("PYTHONPATH")]))
        with open(self.stdout_path, "w") as out, open(self.stderr_path, "w") as err:
            self.process = subprocess.Popen([sys.executable, "-m", "executor.cli", *map(str, argv)], stdout=out,
                                            stderr=err, env=environment, cwd=folder)

    @property
    def pid(self) -> int:
        return self.process.pid

    @property
    def stderr(self) -> str:
        return self.stderr_path.read_text()

    def finish(self) -> int:
        try:
            return self.process.wait(timeout=PATIENCE_S)
        except subprocess.TimeoutExpired:
            self.process.kill()
            raise AssertionError(f"still running after {PATIENCE_S} s; stderr:\n{self.stderr}") from None

    def kill(self) -> None:
        self.process.send_signal(signal.SIGKILL)
        self.process.wait(timeout=PATIENCE_S)


def wait_for(condition, what: str, *, runs: tuple[Run, ...] = ()) -> None:
    """Wait until `condition()` holds; fail (with the runs' stderr) if a run ends first."""
    deadline = time.monotonic() + PATIENCE_S
    while not condition():
        ended = [r for r in runs if r.process.poll() is not None]
        if ended or time.monotonic() > deadline:
            for r in runs:
                if r.process.poll() is None:
                    r.process.kill()
            logs = "\n".join(f"--- pid {r.pid} (exit {r.process.poll()}):\n{r.stderr}" for r in runs)
            raise AssertionError(f"never saw {what}\n{logs}")
        time.sleep(0.05)


def teach(
    folder: Path, cache: Path, task: str, library: Path, *, env: dict[str, str] | None = None, name: str | None = None
) -> Run:
    """`grounded teach --task TASK` on the cached dataset into `library`, writing into
    folder/out_NAME (NAME: the task, unless given)."""
    name = name or task
    return Run(folder, f"teach_{name}", [
        "teach", "--task", task, "--scenario", SMALL, "--teachers", 1, "--demos", DEMOS, "--library", library,
        "--out", folder / f"out_{name}", "--no-transfer",
    ], env={"GROUNDED_CACHE": str(cache), **(env or {})})


def concepts_by_task(library: Path) -> dict[str, list[str]]:
    out: dict[str, list[str]] = {}
    for c in ConceptLibrary.load(library):
        out.setdefault(c.task, []).append(c.id)
    return out


def goal_concept_ids(path: Path) -> list[str]:
    goal = json.loads(path.read_text())
    return [t["concept_id"] for t in goal["criteria"] + goal["expectations"] if t["concept_id"]]


def temporaries(path: Path) -> list[Path]:
    return sorted(path.parent.glob(f".{path.name}.*.tmp"))


# --- the concept library -----------------------------------------------------------------


def test_four_teach_processes_into_one_library_keep_every_tasks_concepts(tmp_path, cache):
    library = tmp_path / "lib.json"
    runs = [teach(tmp_path, cache, task, library) for task in TASKS]
    assert [r.finish() for r in runs] == [0, 0, 0, 0], "\n".join(r.stderr for r in runs)

    lib = ConceptLibrary.load(library)
    ids = [c.id for c in lib]
    assert len(ids) == len(set(ids))
    grouped = concepts_by_task(library)
    assert sorted(grouped) == sorted(TASKS)
    for task in TASKS:
        # Each process grounded every term of its goal, and its goal names the concepts as
        # the library numbers them now, with the very models it learned.
        goal_path = tmp_path / f"out_{task}" / f"goal_{task}.json"
        named = goal_concept_ids(goal_path)
        assert sorted(named) == sorted(grouped[task])
        goal = json.loads(goal_path.read_text())
        terms = goal["criteria"] + goal["expectations"]
        # A place is grounded in at most one frame per role (docs/learner.md, "One place, one
        # frame"; none where "any" explains it as well, "What a first task grounds").
        places = [(t["role"], t["percept"]) for t in terms
                  if t["concept_id"] is not None and t["percept"] in ("location", "shelf_location")]
        assert len(places) == len({r for r, _ in places}), places
        for term in (t for t in terms if t["concept_id"] is not None):
            concept = lib[term["concept_id"]]
            assert concept.task == task and concept.base_percept == term["percept"]
            assert concept.model.mean_.tolist() == pytest.approx(term["model"]["mean"])
    assert lib.to_json()["next_id"] == 1 + len(ids)


def test_a_writer_that_waits_for_the_library_says_so_and_then_adds_to_it(tmp_path, cache):
    library = tmp_path / "lib.json"
    assert teach(tmp_path, cache, "T1", library).finish() == 0
    before = concepts_by_task(library)
    with library_lock(library):
        # Another writer (this test) holds the library: the teach waits, says so, and goes on.
        run = teach(tmp_path, cache, "T2", library)
        wait_for(lambda: f"waiting for {lock_path(library)} held by pid {os.getpid()}" in run.stderr,
                 "the waiting notice", runs=(run,))
        assert run.process.poll() is None
    assert run.finish() == 0, run.stderr
    after = concepts_by_task(library)
    assert after["T1"] == before["T1"] and len(after["T2"]) == len(goal_concept_ids(tmp_path / "out_T2" / "goal_T2.json"))


def test_a_teach_killed_while_writing_the_library_leaves_it_as_it_was(tmp_path, cache):
    library = tmp_path / "lib.json"
    assert teach(tmp_path, cache, "T1", library).finish() == 0
    old = library.read_bytes()

    victim = teach(tmp_path, cache, "T2", library, env={TEST_PAUSE_ENV: f"{library.name}=600"})

    def writing() -> bool:
        holder = read_record(lock_path(library)) or {}
        return holder.get("pid") == victim.pid and any(p.stat().st_size > 0 for p in temporaries(library))

    wait_for(writing, "the teach holding the library's lock with half of it written", runs=(victim,))
    victim.kill()

    assert library.read_bytes() == old
    assert sorted(concepts_by_task(library)) == ["T1"]
    # The dead writer's lock holds nobody up; the next writer says what it took over, clears
    # the half-written temporary file, and adds its concepts to the old ones.
    after = teach(tmp_path, cache, "T3", library)
    assert after.finish() == 0, after.stderr
    assert f"taking over the lock of pid {victim.pid}" in after.stderr and "killed or crashed" in after.stderr
    assert temporaries(library) == []
    grouped = concepts_by_task(library)
    assert sorted(grouped) == ["T1", "T3"]
    assert ConceptLibrary.load(library).to_json()["concepts"][: len(grouped["T1"])] == \
        ConceptLibrary.from_json(json.loads(old)).to_json()["concepts"]


def test_teaches_killed_at_random_moments_never_damage_the_library(tmp_path, cache):
    library = tmp_path / "lib.json"
    assert teach(tmp_path, cache, "T1", library).finish() == 0
    first = {c["id"]: c for c in ConceptLibrary.load(library).to_json()["concepts"]}
    rng = random.Random(22)
    for k in range(5):
        run = teach(tmp_path, cache, TASKS[1 + k % 3], library, name=f"killed{k}")
        time.sleep(rng.uniform(0.3, 3.0))
        run.kill()
        # Whenever the kill came: the library reads, and holds what it held before.
        now = {c["id"]: c for c in ConceptLibrary.load(library).to_json()["concepts"]}
        assert all(now.get(cid) == c for cid, c in first.items())
        first = now
    assert teach(tmp_path, cache, "T4", library).finish() == 0
    assert "T4" in concepts_by_task(library) and temporaries(library) == []


def test_a_label_waits_for_the_library_and_keeps_what_another_writer_added(tmp_path, cache):
    library = tmp_path / "lib.json"
    assert teach(tmp_path, cache, "T1", library).finish() == 0
    cid = concepts_by_task(library)["T1"][0]
    with library_lock(library):
        label = Run(tmp_path, "label", ["concepts", "label", cid, "on the shelf", "--library", library])
        wait_for(lambda: "waiting for" in label.stderr, "the label command waiting", runs=(label,))
        # Meanwhile this test, holding the lock as a teach would, adds a concept.
        lib = ConceptLibrary.load(library)
        added = lib.add(lib[cid].base_percept, lib[cid].model, task="X", role="criterion", n_demonstrations=3)
        write_json_atomic(library, lib.to_json())
    assert label.finish() == 0, label.stderr
    lib = ConceptLibrary.load(library)
    assert lib[cid].label == "on the shelf" and lib[added.id].task == "X"


# --- the dataset cache -------------------------------------------------------------------


def test_two_processes_recording_the_same_dataset_give_one_valid_cache_file(tmp_path):
    cache = tmp_path / "cache"
    scenario, teachers = load_scenario(SMALL), load_teachers()
    entry = cache / "datasets" / f"T1-{dataset_key(scenario, teachers, 'T1', 0, [TEACHER], DEMOS)}.json"
    argv = ["teach", "--task", "T1", "--scenario", SMALL, "--teachers", 1, "--demos", DEMOS]
    # Both start while the entry's lock is held, so both are there when recording begins.
    with FileLock(lock_path(entry)):
        runs = [Run(tmp_path, f"r{k}", [*argv, "--out", tmp_path / f"out{k}"], env={"GROUNDED_CACHE": str(cache)})
                for k in (1, 2)]
        for r in runs:
            wait_for(lambda r=r: f"waiting for {lock_path(entry)}" in r.stderr, "both waiting for the entry", runs=runs)
    assert [r.finish() for r in runs] == [0, 0], "\n".join(r.stderr for r in runs)

    # One recorded it, the other waited for it and reused it; the cache holds that entry only.
    reused = [r for r in runs if f"reusing {entry}" in r.stderr]
    assert len(reused) == 1
    recorder = next(r for r in runs if r is not reused[0])
    assert f"recorded meanwhile by pid {recorder.pid}" in reused[0].stderr
    assert sorted(p.name for p in (cache / "datasets").iterdir()) == [entry.name]
    recorded = Dataset.load(entry)
    assert len(recorded) + len(recorded.dropped) == DEMOS
    for k in (1, 2):
        assert Dataset.load(tmp_path / f"out{k}" / "dataset_T1.json").to_json() == recorded.to_json()


@pytest.mark.parametrize("damage", ["garbage", "truncated", "another format", "another request"])
def test_a_cache_entry_that_fails_to_load_is_recorded_again_with_a_warning(tmp_path, damage, capsys):
    scenario = load_scenario(SMALL)
    good = record_dataset(scenario, "T2", teacher_names=[TEACHER], per_teacher=1, cache_dir=tmp_path)
    (entry,) = (tmp_path / "datasets").glob("T2-*.json")
    text = entry.read_text()
    document = json.loads(text)
    entry.write_text({
        "garbage": "\x00\x01 not json at all",
        "truncated": text[: len(text) // 2],
        "another format": json.dumps({**document, "format": "something-else"}),
        "another request": json.dumps({**document, "meta": {**document["meta"], "seed": 7}}),
    }[damage])
    capsys.readouterr()
    again = record_dataset(scenario, "T2", teacher_names=[TEACHER], per_teacher=1, cache_dir=tmp_path)
    err = capsys.readouterr().err
    assert f"warning: the cached dataset {entry}" in err and "recording it again" in err
    assert again.to_json() == good.to_json()
    assert Dataset.load(entry).to_json() == good.to_json()


# --- run folders -------------------------------------------------------------------------


@pytest.fixture
def dataset_file(tmp_path) -> Path:
    path = tmp_path / "demos.json"
    Dataset(tuple(make_demonstrations("T1", n=2, teachers=2, seed=0))).save(path)
    return path


def _teach_argv(dataset_file: Path, out: Path, *extra: str) -> list[str]:
    return ["teach", "--task", "T1", "--dataset", str(dataset_file), "--out", str(out), *extra]


def test_the_same_out_twice_is_refused_without_overwrite(tmp_path, dataset_file, capsys):
    out = tmp_path / "out"
    assert main(_teach_argv(dataset_file, out)) == 0
    goal = (out / "goal_T1.json").read_bytes()
    capsys.readouterr()

    assert main(_teach_argv(dataset_file, out)) == 2
    err = capsys.readouterr().err
    assert f"--out {out} holds the results of an earlier run" in err and "exit code 0" in err
    assert "pass --overwrite" in err and "or give another --out" in err
    assert (out / "goal_T1.json").read_bytes() == goal

    assert main(_teach_argv(dataset_file, out, "--overwrite")) == 0
    assert read_record(out / ".grounded-run")["exit_code"] == 0


def test_a_folder_with_other_files_is_refused_and_an_empty_one_is_fine(tmp_path, dataset_file, capsys):
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("my notes")
    assert main(_teach_argv(dataset_file, mine)) == 2
    assert f"--out {mine} already holds files that no grounded run wrote (notes.txt)" in capsys.readouterr().err
    assert sorted(p.name for p in mine.iterdir()) == ["notes.txt"]
    empty = tmp_path / "empty"
    empty.mkdir()
    assert main(_teach_argv(dataset_file, empty)) == 0


def test_a_folder_in_use_is_refused_even_with_overwrite_and_a_killed_runs_is_named(tmp_path, dataset_file, capsys):
    out = tmp_path / "out"
    running = Run(tmp_path, "running", _teach_argv(dataset_file, out), env={TEST_PAUSE_ENV: "goal_T1.json=600"})
    wait_for(lambda: bool(list(out.glob(".goal_T1.json.*.tmp"))), "the first run writing its goal", runs=(running,))

    assert main(_teach_argv(dataset_file, out, "--overwrite")) == 2
    err = capsys.readouterr().err
    assert f"--out {out} is in use by a running command, pid {running.pid}" in err
    assert "wait for it to finish or give another --out" in err

    running.kill()
    assert main(_teach_argv(dataset_file, out)) == 2
    err = capsys.readouterr().err
    assert f"holds the files of a run that did not finish (pid {running.pid}" in err and "killed or crashed" in err
    assert main(_teach_argv(dataset_file, out, "--overwrite")) == 0


def test_two_commands_started_together_on_one_out_one_is_refused(tmp_path, dataset_file):
    out = tmp_path / "out"
    runs = [Run(tmp_path, f"r{k}", _teach_argv(dataset_file, out), env={TEST_PAUSE_ENV: "goal_T1.json=2"})
            for k in (1, 2)]
    codes = sorted(r.finish() for r in runs)
    assert codes == [0, 2]
    refused = next(r for r in runs if r.process.returncode == 2)
    assert f"--out {out}" in refused.stderr and ("in use by a running command" in refused.stderr
                                                 or "holds the results of an earlier run" in refused.stderr)


def test_demo_without_out_claims_a_new_timestamped_folder(tmp_path, monkeypatch):
    import argparse

    from executor.commands import run_folder

    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(run_folder.time, "strftime", lambda fmt, *_: fmt.replace("%Y%m%d-%H%M%S", "20260101-120000"))
    try:
        first = run_folder.claim_out(argparse.Namespace(out=run_folder.TIMESTAMPED))
        (first / "report.json").write_text("{}")
        # A second demo in the same second (here: in the same process) gets a folder of its own.
        second = run_folder.claim_out(argparse.Namespace(out=run_folder.TIMESTAMPED))
    finally:
        run_folder.release_claims(0)
    assert (first, second) == (Path("runs/20260101-120000"), Path("runs/20260101-120000-2"))


def test_every_command_that_writes_an_out_folder_takes_overwrite():
    from executor.cli import build_parser

    subparsers = next(a for a in build_parser()._actions if a.dest == "command")
    for name, parser in subparsers.choices.items():
        options = {o for action in parser._actions for o in action.option_strings}
        if "--out" in options:
            assert "--overwrite" in options, name
