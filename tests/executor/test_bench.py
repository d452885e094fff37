"""Smoke test of `make bench`: the cheap sections on one layout, one run each, and the
planner comparison on two queries with a short optimisation; output keys and sane values."""

import json
import math
import subprocess

import pytest

pytest.importorskip("pydrake")

from executor.experiments.bench import SECTIONS, Bench, format_table, main  # noqa: E402
from executor.motion.trajopt import KtoParams  # noqa: E402

CHEAP = ("perception", "ik", "path", "timing", "planners")


@pytest.fixture(scope="module")
def results():
    # 40 SNOPT iterations: the comparison's mechanics, not its figures (the default is 300).
    bench = Bench(repeats=1, layouts=1, queries=2, kto=KtoParams(iterations=40))
    return {name: SECTIONS[name](bench) for name in CHEAP}


def _times(figures):
    return {k: v for k, v in figures.items() if k.endswith(("_ms", "_s")) and math.isfinite(v)}


def test_every_section_reports_positive_times(results):
    for name, figures in results.items():
        times = _times(figures)
        assert times, f"{name} reports no time"
        assert all(v > 0 for v in times.values()), (name, times)


def test_sections_report_their_figures(results):
    assert {"render_frame_ms", "perceive_frame_ms", "beliefs_per_frame"} <= set(results["perception"])
    assert results["perception"]["beliefs_per_frame"] >= 1
    assert {"key_pose_ms", "pregrasp_ms", "grasp_ms", "lift_ms", "preplace_ms", "solved_rate"} <= set(results["ik"])
    assert results["ik"]["key_poses"] >= 1
    assert {"query_ms", "search_query_ms", "straight_share", "success_rate"} <= set(results["path"])
    assert results["path"]["queries"] >= 2
    assert results["timing"]["trajectories"] >= 1 and results["timing"]["trajectory_duration_s"] > 0


def test_rates_are_shares(results):
    rates = {(name, k): v for name, f in results.items() for k, v in f.items() if k.endswith(("_rate", "_share"))}
    assert rates
    for key, value in rates.items():
        assert math.isnan(value) or 0.0 <= value <= 1.0, (key, value)


def test_planner_comparison_covers_both_planners_on_the_same_queries(results):
    figures = results["planners"]
    assert figures["queries"] == 2
    for planner in ("ompl", "kto"):
        for figure in ("solved_rate", "success_rate", "median_ms", "min_clearance_mm", "median_length_rad"):
            assert f"{planner}_{figure}" in figures
        assert figures[f"{planner}_median_ms"] > 0
    # The product's planner solves the queries its own key poses came with, clear of
    # everything by at least the checker's padding (3 mm, less a rounding of the dense check).
    assert figures["ompl_success_rate"] == 1.0
    assert figures["ompl_min_clearance_mm"] > 2.5
    assert figures["kto_success_rate"] <= figures["kto_solved_rate"]


def test_main_writes_json_and_prints_the_table(tmp_path, capsys):
    out = tmp_path / "bench.json"
    assert main(["--only", "perception", "--repeats", "1", "--out", str(out)]) == 0
    document = json.loads(out.read_text())
    assert list(document) == ["perception"]
    assert document["perception"]["perceive_frame_ms"] > 0
    printed = capsys.readouterr().out
    assert "perception (medians)" in printed and "perceive_frame_ms" in printed


def test_table_puts_the_planners_side_by_side():
    table = format_table({"planners": {"queries": 2, "ompl_median_ms": 10.0, "kto_median_ms": 300.0}})
    row = next(line for line in table.splitlines() if "median_ms" in line)
    assert row.split()[1:] == ["10", "300"]


def test_a_baseline_revision_runs_the_same_sections_first_and_both_print_side_by_side(tmp_path, capsys):
    from executor import PROJECT_ROOT

    head = subprocess.run(["git", "-C", str(PROJECT_ROOT), "rev-parse", "HEAD"], capture_output=True, text=True,
                          check=True).stdout.strip()
    out = tmp_path / "bench.json"
    assert main(["--only", "perception", "--repeats", "1", "--out", str(out), "--baseline", "HEAD"]) == 0
    document = json.loads(out.read_text())
    assert document["baseline"]["commit"] == head
    assert document["baseline"]["perception"]["perceive_frame_ms"] > 0
    assert document["perception"]["perceive_frame_ms"] > 0
    row = next(line for line in capsys.readouterr().out.splitlines() if "perceive_frame_ms" in line)
    before, after, ratio = (float(v) for v in row.split()[1:])
    assert ratio == pytest.approx(after / before, rel=0.01)
    # The temporary worktree is gone.
    trees = subprocess.run(["git", "-C", str(PROJECT_ROOT), "worktree", "list"], capture_output=True, text=True).stdout
    assert "bench-baseline-" not in trees


def test_a_baseline_that_is_no_commit_is_named_with_the_fix(tmp_path):
    with pytest.raises(SystemExit, match=r"--baseline 'no-such-revision': not a commit .*--baseline main"):
        main(["--only", "perception", "--out", str(tmp_path / "b.json"), "--baseline", "no-such-revision"])
    assert not (tmp_path / "b.json").exists()


def test_the_planning_section_plans_the_first_pick_and_place_of_a_task_as_evaluate_draws_it():
    bench = Bench(repeats=2)
    seconds = bench.first_plans("T1")
    assert len(seconds) == 2
    assert all(s is not None and 0 < s < 60 for s in seconds)
