"""Bad input: each gets a clear message and exit code 2, and no existing file is damaged."""

import hashlib
import json

import pytest

from executor.cli import main
from executor.world.scenario import DEFAULT_SCENARIO
from learning import ConceptLibrary, GoalLearner
from learning.synthetic import make_demonstrations
from perception.percepts import PerceptSet, PerceptSpec
from perception.state import Dataset, Demonstration


def _digest(path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _run(argv, capsys) -> tuple[int, str]:
    code = main([str(a) for a in argv])
    return code, capsys.readouterr().err


@pytest.fixture
def dataset_file(tmp_path):
    path = tmp_path / "demos.json"
    Dataset(tuple(make_demonstrations("T1", n=2, teachers=2, seed=0))).save(path)
    return path


def test_malformed_yaml(tmp_path, capsys):
    bad = tmp_path / "bad.scenario.yaml"
    bad.write_text("name: broken\ntable: {top_z: 0.75\n")
    code, err = _run(["render", "--scenario", bad, "--out", tmp_path / "out"], capsys)
    assert code == 2 and str(bad) in err and "malformed YAML" in err and "line" in err
    assert not (tmp_path / "out").exists()


def test_misspelt_key_names_the_key_and_the_fix(tmp_path, capsys):
    bad = tmp_path / "typo.scenario.yaml"
    bad.write_text(DEFAULT_SCENARIO.read_text().replace("  top_z: 0.75", "  top_zz: 0.75"))
    code, err = _run(["render", "--scenario", bad, "--out", tmp_path / "out"], capsys)
    assert code == 2 and "table.top_zz: unknown key; did you mean 'top_z'?" in err and str(bad) in err


def test_missing_file(tmp_path, capsys):
    code, err = _run(["render", "--scenario", tmp_path / "nowhere.yaml", "--out", tmp_path / "out"], capsys)
    assert code == 2 and "no such scenario file" in err
    code, err = _run(["teach", "--task", "T1", "--dataset", tmp_path / "nowhere.json", "--out", tmp_path / "o"], capsys)
    assert code == 2 and "no such dataset file" in err


def test_corrupt_library_is_refused_and_left_as_it_was(tmp_path, dataset_file, capsys):
    library = tmp_path / "lib.json"
    library.write_text('{"format": "grounded-goals.concepts", "version": 1, "percepts": [')
    before = _digest(library)
    code, err = _run(["teach", "--task", "T1", "--dataset", dataset_file, "--library", library,
                      "--out", tmp_path / "out", "--no-transfer"], capsys)
    assert code == 2 and str(library) in err and "corrupt or truncated" in err
    assert _digest(library) == before
    code, err = _run(["concepts", "list", "--library", library], capsys)
    assert code == 2 and "corrupt or truncated" in err


def test_library_of_another_percept_set_is_refused(tmp_path, dataset_file, capsys):
    library = tmp_path / "lib.json"
    other = ConceptLibrary(PerceptSet([PerceptSpec("location", 2, 0.05)]))
    other.save(library)
    before = _digest(library)
    code, err = _run(["teach", "--task", "T1", "--dataset", dataset_file, "--library", library,
                      "--out", tmp_path / "out"], capsys)
    assert code == 2 and "another percept set" in err and "re-teach" in err
    assert _digest(library) == before


def test_dataset_with_zero_usable_demonstrations(tmp_path, capsys):
    still = [Demonstration(d.start, d.start, teacher=d.teacher, task="T1", id=d.id)
             for d in make_demonstrations("T1", n=2, teachers=1, seed=0)]
    path = tmp_path / "still.json"
    Dataset(tuple(still)).save(path)
    library = tmp_path / "lib.json"
    ConceptLibrary().save(library)
    before = _digest(library)
    code, err = _run(["teach", "--task", "T1", "--dataset", path, "--library", library, "--out", tmp_path / "o"], capsys)
    assert code == 2 and "none of the 2 demonstrations is usable" in err and "no belief changed" in err
    assert _digest(library) == before


def test_malformed_dataset_names_the_field(tmp_path, dataset_file, capsys):
    data = json.loads(dataset_file.read_text())
    data["demonstrations"][0]["start"]["beliefs"][0]["values"]["hue"] = [0.5]
    dataset_file.write_text(json.dumps(data))
    code, err = _run(["teach", "--task", "T1", "--dataset", dataset_file, "--out", tmp_path / "o"], capsys)
    assert code == 2 and "demonstrations[0].start.beliefs[0].values.hue: expected 16 values, got 1" in err


def test_unknown_task_and_bad_numbers(tmp_path, capsys):
    code, err = _run(["teach", "--task", "T9", "--out", tmp_path / "o"], capsys)
    assert code == 2 and "unknown task 'T9'" in err
    code, err = _run(["teach", "--task", "T1", "--demos", "0", "--out", tmp_path / "o"], capsys)
    assert code == 2 and "--demos 0 must be at least 1" in err
    code, err = _run(["experiment", "small", "--workers", "0", "--out", tmp_path / "o"], capsys)
    assert code == 2 and "--workers 0" in err


def test_a_good_teach_writes_goal_summary_and_library(tmp_path, dataset_file, capsys):
    library = tmp_path / "lib.json"
    code = main(["teach", "--task", "T1", "--dataset", str(dataset_file), "--library", str(library),
                 "--out", str(tmp_path / "out"), "--no-transfer"])
    assert code == 0
    goal = json.loads((tmp_path / "out" / "goal_T1.json").read_text())
    # Every term is grounded but the place in the frame it is not grounded in (hE's) and what
    # "any" explains as well: T1's markers come in every colour and start anywhere.
    terms = goal["criteria"] + goal["expectations"]
    assert len(ConceptLibrary.load(library)) == sum(t["concept_id"] is not None for t in terms)
    assert {(t["role"], t["percept"]) for t in terms if t["concept_id"] is None} == {
        ("criterion", "hue"), ("criterion", "location"), ("criterion", "shelf_location"), ("expectation", "location")}
    summary = (tmp_path / "out" / "summary_T1.txt").read_text()
    assert "not grounded: hue (criterion: 'any colour' explains its values as well)" in summary
    assert "location (expectation: its place is grounded in another frame)" in summary
    assert goal["format"] == "grounded-goals.goal" and goal["n_demonstrations"] == 4
    assert GoalLearner().clone() is not None


def _location_goal(task: str, centre, path):
    """A goal whose criteria accept anything on the table and whose expectation is a 10 cm
    location region centred at `centre` (robot frame)."""
    import numpy as np

    from learning.goal import CRITERION, EXPECTATION, GoalTerm, TaskGoal
    from learning.model import PerceptModel

    rng = np.random.default_rng(0)
    anywhere = PerceptModel().fit(rng.uniform([0.2, -0.6], [0.9, 0.6], size=(40, 2)))
    target = PerceptModel().fit(np.asarray(centre) + rng.uniform(-0.05, 0.05, size=(40, 2)))
    goal = TaskGoal(task, (GoalTerm("location", CRITERION, anywhere),), (GoalTerm("location", EXPECTATION, target),))
    return goal.save(path)


def test_task_with_no_qualifying_object(tmp_path, capsys):
    scenario = tmp_path / "no_purple.scenario.yaml"
    text = DEFAULT_SCENARIO.read_text()
    assert "    kinds: [marker]\n    source: table" in text
    scenario.write_text(text.replace("    kinds: [marker]\n    source: table",
                                     "    kinds: [marker]\n    colours: [purple]\n    source: table"))
    goal = _location_goal("T1", [0.5, 0.0], tmp_path / "goal_T1.json")
    before = _digest(goal)
    code, err = _run(["execute", "--task", "T1", "--scenario", scenario, "--goal", goal, "--no-replay",
                      "--out", tmp_path / "out"], capsys)
    assert code == 2
    assert f"no object of scenario {scenario} qualifies for T1" in err and "a purple marker" in err
    assert "add one under 'objects:'" in err
    code, err = _run(["teach", "--task", "T1", "--scenario", scenario, "--out", tmp_path / "taught"], capsys)
    assert code == 2 and "qualifies for T1" in err
    assert _digest(goal) == before and not (tmp_path / "out").exists() and not (tmp_path / "taught").exists()


def test_target_region_beyond_the_robots_reach(tmp_path, capsys):
    goal = _location_goal("T2", [2.5, -1.0], tmp_path / "goal_T2.json")
    out = tmp_path / "out"
    out.mkdir()
    (out / "report.json").write_text('{"kept": true}')
    before = _digest(out / "report.json")
    # Even allowed to overwrite the earlier report, a run refused for its goal leaves it.
    code, err = _run(["execute", "--task", "T2", "--goal", goal, "--no-replay", "--out", out, "--overwrite"], capsys)
    assert code == 2
    assert "the goal's target region (hE location, centred at x=2.50 m, y=-1.00 m" in err
    assert "beyond the robot's reach" in err and "teach it again in this scenario" in err
    assert _digest(out / "report.json") == before and sorted(p.name for p in out.iterdir()) == ["report.json"]


def test_dataset_of_another_task(tmp_path, capsys):
    from executor import PROJECT_ROOT

    example = PROJECT_ROOT / "docs" / "example_dataset.json"
    code, err = _run(["teach", "--task", "T1", "--dataset", example, "--out", tmp_path / "out"], capsys)
    assert code == 2 and f"{example}: demonstrations[].task: no demonstration is of task 'T1', only of 'tidy'" in err
    assert not (tmp_path / "out").exists()
    # The example teaches its own task.
    code, _ = _run(["teach", "--task", "tidy", "--dataset", example, "--out", tmp_path / "out"], capsys)
    assert code == 0 and (tmp_path / "out" / "goal_tidy.json").is_file()
