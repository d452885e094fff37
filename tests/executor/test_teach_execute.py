"""The teach-then-execute curve, small: goals learned from n demonstrations with the
concepts of T1 and T2 and without, executed by the humanoid in a new scene, measured over
the whole task; and its command's stated defaults agreeing with the protocol's."""

import json

import pytest

from executor.cli import main
from executor.commands.experiment import TEACH_EXECUTE_DEFAULTS
from executor.experiments.teach_execute import TeachExecuteConfig, parse_demos
from executor.world.scenario import SCENARIOS_DIR

SMALL = SCENARIOS_DIR / "test_small.scenario.yaml"


def test_the_command_states_the_protocols_defaults():
    config = TeachExecuteConfig()
    assert TEACH_EXECUTE_DEFAULTS == {
        "tasks": ",".join(config.tasks), "demos": ",".join("all" if n is None else str(n) for n in config.demos),
        "orderings": config.orderings, "scenes": config.scenes}
    assert parse_demos(TEACH_EXECUTE_DEFAULTS["demos"]) == config.demos


@pytest.mark.parametrize("text", ["0", "1,x", "2,-1", ""])
def test_bad_demonstration_counts_are_refused(text):
    with pytest.raises(ValueError, match="neither a number"):
        parse_demos(text)


def test_bad_protocols_are_refused():
    with pytest.raises(ValueError, match="orderings=0"):
        TeachExecuteConfig(orderings=0)
    with pytest.raises(ValueError, match="demos="):
        TeachExecuteConfig(demos=(0,))


@pytest.fixture(scope="module")
def curve(tmp_path_factory):
    out = tmp_path_factory.mktemp("teach_execute")
    code = main(["experiment", "teach-execute", "--scenario", str(SMALL), "--tasks", "T3", "--demos", "1,all",
                 "--orderings", "2", "--scenes", "1", "--teachers", "2", "--per-teacher", "3", "--out", str(out)])
    assert code == 0
    return out, json.loads((out / "teach_execute.json").read_text())


def test_the_curve_has_both_modes_every_n_and_their_spread(curve):
    out, document = curve
    row = document["tasks"]["T3"]
    total = row["demonstrations"]
    assert row["n"] == [1, total] and 1 <= total <= 6 and row["scene_seeds"] == [5000]
    for mode in ("grounded", "continuous"):
        figures = row[mode]
        for key in ("completion_true", "wrong_move_rate", "missed_share"):
            assert set(figures[key]) == {"mean", "std", "min", "max"} and len(figures[key]["mean"]) == 2
            assert len(figures["per_ordering"][key]) == 2 and all(len(c) == 2 for c in figures["per_ordering"][key])
        for k, mean in enumerate(figures["completion_true"]["mean"]):
            cells = figures["per_ordering"]["completion_true"][k]
            assert 0.0 <= figures["completion_true"]["min"][k] <= mean <= figures["completion_true"]["max"][k] <= 1
            assert mean == pytest.approx(sum(cells) / len(cells), abs=1e-4)
        # Every ordering of all the demonstrations learns the same goal: no spread at n = all.
        assert figures["completion_true"]["std"][-1] == 0.0
    # That goal is executed once per scene and mode, not once per ordering.
    assert document["goals"] == 8 and document["executions"] <= 6
    assert document["protocol"]["transfer_from"] == {"T3": ["T1", "T2"]}
    assert (out / "fig_teach_execute.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
