"""`grounded demo` end to end, made small: what it writes, and its replay in Chromium.

The full demo (five teachers, eight demonstrations each of T1 and T2) runs for minutes; here
two teachers give three demonstrations each on the small scenario, and the rest of the loop
is the demo's own: grounding, T5 from two demonstrations with the library, execution, the
replay and the figure.
"""

import json

from executor.cli import main
from executor.world.scenario import SCENARIOS_DIR
from tests.executor.browser import assert_scene_drawn

SMALL = SCENARIOS_DIR / "test_small.scenario.yaml"


def test_a_small_demo_writes_everything_and_its_replay_opens(tmp_path, capsys):
    out = tmp_path / "demo"
    code = main(["demo", "--scenario", str(SMALL), "--teachers", "2", "--demos", "3", "--seed", "0",
                 "--out", str(out)])
    printed = capsys.readouterr().out
    assert code in (0, 1), printed
    for name in ("replay.html", "report.json", "goal_T1.json", "goal_T2.json", "goal_T5.json", "summary_T5.txt",
                 "concepts.json", "fig4_concepts.png"):
        assert (out / name).is_file(), name
    report = json.loads((out / "report.json").read_text())
    assert report["task"] == "T5" and report["goal"] == str(out / "goal_T5.json")
    # The robot did part of the task at least: something it selected ended in the true target.
    assert report["true_work"] >= 1 and report["completed_true"] >= 1, report["objects"]
    # The exit code says whether the whole task was done, selected or not.
    assert code == (0 if report["succeeded"] else 1)
    assert report["succeeded"] == (report["completed_true"] == report["true_work"] and report["wrong_moves"] == 0
                                   and all(o["stage"] == "done" for o in report["objects"]))
    # The printed table shows the whole task: every object the task wanted moved, selected
    # or not, and the figures.
    for o in report["objects"]:
        if o["wanted"]:
            assert o["truth"] in printed
    assert f"whole task: {report['completed_true']} of the {report['true_work']} objects" in printed
    assert f"Open: {out / 'replay.html'}" in printed
    library = json.loads((out / "concepts.json").read_text())
    assert {c["task"] for c in library["concepts"]} >= {"T1", "T2"}
    assert_scene_drawn(out / "replay.html")


def test_demo_refuses_bad_counts(tmp_path, capsys):
    assert main(["demo", "--teachers", "9", "--out", str(tmp_path / "d")]) == 2
    assert "--teachers 9 must be between 1 and 5" in capsys.readouterr().err
    assert main(["demo", "--demos", "0", "--out", str(tmp_path / "d")]) == 2
    assert "--demos 0 must be at least 1" in capsys.readouterr().err
    assert not (tmp_path / "d").exists()
