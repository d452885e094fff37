"""The paper's experiment, small: every output written, with the structure a reader needs."""

import json

import pytest

from executor.cli import main
from executor.world.scenario import SCENARIOS_DIR

REQUIRED_HELDOUT = ("criteria_precision", "criteria_recall", "goal_precision", "goal_recall")


@pytest.fixture(scope="module")
def experiment(tmp_path_factory):
    out = tmp_path_factory.mktemp("experiment")
    assert main(["experiment", "small", "--out", str(out), "--scenario",
                 str(SCENARIOS_DIR / "test_small.scenario.yaml"), "--no-cache"]) == 0
    return out, json.loads((out / "results.json").read_text())


def test_results_hold_table1_curves_concepts_and_heldout(experiment):
    out, results = experiment
    table1 = results["table1"]
    assert list(table1) == ["T1", "T2", "T3", "T4", "T5"]
    for task, row in table1.items():
        assert 0.0 <= row["continuous"] <= 1.0
        assert ("grounded" in row) == (task in ("T3", "T4", "T5"))
        assert 1 <= row["demonstrations"] <= row["recorded"] == 8
    curve = results["learning_curve"]
    assert curve["task"] == "T5" and len(curve["n"]) == len(curve["continuous"]) == len(curve["grounded"])
    assert curve["per_teacher"] and set(curve["per_teacher"]) <= {"ann", "ben"}
    assert all({"id", "label", "base_percept", "task", "role"} <= set(c) for c in results["concepts"])
    assert {c["task"] for c in results["concepts"]} == {"T1", "T2"}
    assert any(c["label"] == "on the shelf" and c["role"] == "expectation" for c in results["concepts"])
    for task, h in results["heldout"].items():
        assert h["objects"] == 2 * 5 and all(k in h for k in REQUIRED_HELDOUT), task
    assert results["paper_table1"]["T5"]["grounded"] == 75.0


def test_tables_figures_and_library_are_written(experiment):
    out, _ = experiment
    table = (out / "table1.md").read_text()
    assert "| T3 | 83.78% | 86.49% |" in table
    for figure in ("fig5_learning_curve.png", "fig4_concepts.png"):
        assert (out / figure).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert (out / figure).stat().st_size > 20_000
    library = json.loads((out / "concepts.json").read_text())
    assert library["format"] == "grounded-goals.concepts" and len(library["concepts"]) >= 9
