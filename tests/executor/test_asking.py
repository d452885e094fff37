"""The robot asks: who answers (a scripted person at the terminal, the simulated teacher, a
file replayed), `grounded teach --ask` end to end and replayed, and a small questions
experiment."""

import io
import json
import shutil

import numpy as np
import pytest

from executor.cli import main
from executor.commands.experiment import QUESTIONS_DEFAULTS
from executor.experiments.questions_experiment import QuestionsConfig, run_questions
from executor.teaching.asking import (
    QuestionScene,
    ReplayAnswerer,
    ReplayMismatch,
    SimulatedTeacher,
    TerminalAnswerer,
    true_answer,
)
from executor.teaching.teachers import load_teachers
from executor.world.scenario import SCENARIOS_DIR, load_scenario
from executor.world.tasks import ObjectTruth, ShelfPose
from learning.goal import CRITERION, EXPECTATION, TaskGoal
from learning.questions import DONE, FEATURE, LABEL, NO, SKIP, YES, Question
from perception.state import Belief, WorldState

SMALL = SCENARIOS_DIR / "test_small.scenario.yaml"


@pytest.fixture(scope="module")
def scenario():
    return load_scenario(SMALL)


def _scene(scenario) -> QuestionScene:
    belief = Belief("b1", {"width": [0.07], "location": [0.3, 0.1]}, centroid_px=(320.0, 240.0), truth="teabag_red")
    return QuestionScene(0, WorldState((belief,)), (), ShelfPose.default(scenario),
                         rgb=np.full((480, 640, 3), 90, dtype=np.uint8))


def test_a_person_at_the_terminal_answers_y_n_done_or_skip_with_the_object_marked(scenario, tmp_path):
    out = io.StringIO()
    person = TerminalAnswerer(scenario, tmp_path, stdin=io.StringIO("maybe\ny\n  SKIP \nno\n"), stdout=out)
    label = Question(LABEL, "b1", values={"width": [0.07]}, label="b1 (teabag red)")
    assert person.answer(label, _scene(scenario)) == YES
    assert "'maybe' is not an answer" in out.getvalue()
    assert "Should b1 (teabag red) be moved too?" in out.getvalue()
    image = tmp_path / "question_1.png"
    assert image.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and f"(see {image})" in out.getvalue()
    colour = Question(FEATURE, "colour", percepts=("hue",))
    assert person.answer(colour, _scene(scenario)) == SKIP
    assert person.answer(colour, _scene(scenario)) == NO
    # The end of input stops the asking.
    assert person.answer(colour, _scene(scenario)) is None and "end of input" in out.getvalue()
    # "done" (it is one of them, and already where it must be) answers a label query only.
    out = io.StringIO()
    person = TerminalAnswerer(scenario, tmp_path, stdin=io.StringIO("done\nd\nskip\n"), stdout=out)
    assert person.answer(label, _scene(scenario)) == DONE
    assert person.answer(colour, _scene(scenario)) == SKIP
    assert "'done' answers 'should this one be moved too?'" in out.getvalue()
    assert "answer [y/n/done/skip]" in out.getvalue() and "answer [y/n/skip]" in out.getvalue()


def test_the_simulated_teacher_answers_from_the_true_predicate(scenario):
    scene = _scene(scenario)
    features = {(role, name): true_answer(Question(FEATURE, name, role=role, percepts=percepts), scene, scenario, "T4")
                for role in (CRITERION, EXPECTATION)
                for name, percepts in (("colour", ("hue",)), ("shape", ("width", "corners")),
                                       ("location", ("location",)))}
    # T4, tea bags of any colour from the table to its right side.
    assert features == {(CRITERION, "colour"): NO, (CRITERION, "shape"): YES, (CRITERION, "location"): YES,
                        (EXPECTATION, "colour"): NO, (EXPECTATION, "shape"): NO, (EXPECTATION, "location"): YES}
    # Where an object starts matters to T4 (a tea bag on the shelf is not to be moved) and to
    # T5 (from the shelf), not to T3: from the table to the shelf, every green tea bag not yet
    # on the shelf is on the table.
    place = Question(FEATURE, "location", percepts=("location", "shelf_location"))
    assert [true_answer(place, scene, scenario, t) for t in ("T3", "T4", "T5")] == [NO, YES, YES]
    # An object perception saw but that is no one object is skipped.
    assert true_answer(Question(LABEL, "b9", values={"width": [0.07]}), scene, scenario, "T4") == SKIP
    # Wrong at the rate set, from its seed: one draw per question.
    liar = SimulatedTeacher(scenario, "T4", wrong_answer_rate=0.4, seed=3)
    colour = Question(FEATURE, "colour", percepts=("hue",))
    replies = [liar.answer(colour, scene) for _ in range(200)]
    assert 60 <= replies.count(YES) <= 100 and liar.wrong == replies.count(YES)
    with pytest.raises(ValueError, match="wrong_answer_rate=0.5"):
        SimulatedTeacher(scenario, "T4", wrong_answer_rate=0.5)


def test_asked_about_an_object_already_where_it_must_be_the_teacher_says_done(scenario):
    # T4: tea bags of any colour from the table to its right side (y < 0 there).
    def resting(name: str, kind: str, colour: str, x: float, y: float) -> ObjectTruth:
        X_WO = np.eye(4)
        X_WO[:3, 3] = [x, y, 0.75 + scenario.kinds[kind].size[2] / 2]
        return ObjectTruth(name, kind, colour, X_WO)

    truths = (resting("teabag_red", "teabag", "red", 0.34, -0.225),
              resting("teabag_green", "teabag", "green", 0.34, 0.225),
              resting("marker_blue", "marker", "blue", 0.30, -0.225))
    beliefs = tuple(Belief(f"b{i}", {"width": [0.07]}, centroid_px=(320.0, 240.0), truth=t.name)
                    for i, t in enumerate(truths))
    scene = QuestionScene(0, WorldState(beliefs), truths, ShelfPose.default(scenario))
    replies = [true_answer(Question(LABEL, b.id, values={"width": [0.07]}), scene, scenario, "T4") for b in beliefs]
    # Done already, still to move, and no tea bag at all (where it lies does not matter).
    assert replies == [DONE, YES, NO]
    # A wrong "done" is a "yes": the teacher thought it still had to be moved.
    liar = SimulatedTeacher(scenario, "T4", wrong_answer_rate=0.4, seed=3)
    done = Question(LABEL, "b0", values={"width": [0.07]})
    answers = [liar.answer(done, scene) for _ in range(100)]
    assert set(answers) == {DONE, YES} and liar.wrong == answers.count(YES)


def test_replayed_answers_must_be_for_the_questions_asked(scenario, tmp_path):
    path = tmp_path / "answers.json"
    path.write_text(json.dumps({"answers": [{"kind": "feature", "subject": "colour", "reply": "no"}]}))
    replay = ReplayAnswerer(path)
    with pytest.raises(ReplayMismatch, match="answer 1 is for"):
        replay.answer(Question(FEATURE, "shape", percepts=("width",)), _scene(scenario))
    replay = ReplayAnswerer(path)
    assert replay.answer(Question(FEATURE, "colour", percepts=("hue",)), _scene(scenario)) == NO
    assert replay.answer(Question(FEATURE, "colour", percepts=("hue",)), _scene(scenario)) is None


def test_the_command_states_the_protocols_defaults():
    config = QuestionsConfig()
    assert QUESTIONS_DEFAULTS == {"orderings": config.orderings, "q": ",".join(map(str, config.q_values)),
                                  "demonstrations": config.demonstrations, "heldout_scenes": config.heldout_scenes,
                                  "execute_orderings": config.execute_orderings,
                                  "execute_scenes": config.execute_scenes}


@pytest.fixture(scope="module")
def library(tmp_path_factory):
    folder = tmp_path_factory.mktemp("library")
    lib = folder / "lib.json"
    for task in ("T1", "T2"):
        assert main(["teach", "--task", task, "--scenario", str(SMALL), "--teachers", "2", "--demos", "3",
                     "--no-transfer", "--library", str(lib), "--out", str(folder / task)]) == 0
    return lib


def test_teach_asks_at_the_terminal_and_a_replay_of_its_answers_learns_the_same_goal(library, tmp_path, monkeypatch,
                                                                                   capsys):
    before = tmp_path / "before.json"
    shutil.copy(library, before)
    first = tmp_path / "asked"
    monkeypatch.setattr("sys.stdin", io.StringIO("y\nn\n"))
    args = ["teach", "--task", "T5", "--scenario", str(SMALL), "--teachers", "1", "--demos", "2", "--ask", "2"]
    assert main([*args, "--answer", "terminal", "--library", str(library), "--out", str(first)]) == 0
    printed = capsys.readouterr().out
    answers = json.loads((first / "answers_T5.json").read_text())
    assert [a["reply"] for a in answers["answers"]] == [YES, NO] and answers["format"] == "grounded-goals.answers"
    assert all(a["by"] == "terminal" for a in answers["answers"])
    assert (first / "question_1.png").is_file() and "Q1." in printed and "answer [y/n/skip]" in printed
    goal = json.loads((first / "goal_T5.json").read_text())
    assert [q["reply"] for q in goal["questions"]] == [YES, NO]
    TaskGoal.load(first / "goal_T5.json")  # the provenance does not stop the goal from loading
    assert "questions (2 asked" in (first / "summary_T5.txt").read_text()
    # Replayed from the file, with the library as it was: the same questions, the same goal.
    again = tmp_path / "replayed"
    assert main([*args, "--answers-file", str(first / "answers_T5.json"), "--library", str(before),
                 "--out", str(again)]) == 0
    replayed = json.loads((again / "goal_T5.json").read_text())
    assert [(q["kind"], q["subject"], q["reply"]) for q in replayed["questions"]] == [
        (q["kind"], q["subject"], q["reply"]) for q in goal["questions"]]
    for key in ("criteria", "expectations"):
        assert [t["model"] for t in replayed[key]] == [t["model"] for t in goal[key]]
    # Asking needs a library and a count.
    assert main(["teach", "--task", "T5", "--scenario", str(SMALL), "--ask", "2", "--out", str(tmp_path / "x")]) == 2
    assert "grounded teach --task T1 --library lib.json" in capsys.readouterr().err
    assert main(["teach", "--task", "T5", "--scenario", str(SMALL), "--answer", "terminal", "--library",
                 str(before), "--out", str(tmp_path / "y")]) == 2
    assert "only apply with --ask N" in capsys.readouterr().err


def test_a_small_questions_experiment_writes_its_table_and_figure(library, tmp_path):
    # The library fixture's teachers: T1 and T2 come from the dataset cache.
    names = tuple(t.name for t in load_teachers().teachers[:2])
    config = QuestionsConfig(orderings=2, q_values=(0, 1), heldout_scenes=2, question_scenes=2, execute_orderings=0,
                             teacher_names=names, per_teacher=3)
    document = run_questions(load_scenario(SMALL), tmp_path, tasks=["T3"], config=config)
    row = document["tasks"]["T3"]
    assert row["q"] == [0, 1] and row["demonstrations"] == 2
    assert row["chosen"][0] == row["random"][0] == row["passive"][0]
    assert all(0.0 <= v <= 1.0 for arm in ("chosen", "random", "passive") for v in row[arm])
    assert json.loads((tmp_path / "questions.json").read_text()) == json.loads(json.dumps(document))
    assert (tmp_path / "questions.png").read_bytes()[:4] == b"\x89PNG"
