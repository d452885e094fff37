"""The true predicates (regions, qualification, satisfaction) and the seeded layouts."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from executor.world.footprints import convex_distance
from executor.world.layout import Layout, LayoutError, footprint, sample_layout
from executor.world.scenario import load_scenario
from executor.world.tasks import (
    ObjectTruth,
    Region,
    ShelfPose,
    in_task,
    location,
    marker_polygon,
    qualifies,
    rectangle,
    region,
    satisfies,
    shelf_polygon,
    table_polygon,
    target_signed_distance,
)


@pytest.fixture(scope="module")
def scenario():
    return load_scenario()


def _truth(scenario, name, x, y, support="table", yaw=0.0):
    spec = scenario.object(name)
    kind = scenario.kinds[spec.kind]
    z = (scenario.shelf_z() if support == "shelf" else scenario.table.top_z) + 0.5 * kind.size[2]
    X = np.eye(4)
    X[:2, :2] = [[math.cos(yaw), -math.sin(yaw)], [math.sin(yaw), math.cos(yaw)]]
    X[:3, 3] = [x, y, z]
    return ObjectTruth(name, spec.kind, spec.colour, X)


def test_region_signed_distance_is_positive_inside_and_metric():
    square = Region("r", (rectangle([0, 0], [1, 1]),), (rectangle([0, 0], [0.2, 0.2]),), 0.0)
    assert square.signed_distance([0.4, 0.0]) == pytest.approx(0.1)
    assert square.signed_distance([0.6, 0.0]) == pytest.approx(-0.1)
    assert square.signed_distance([0.0, 0.0]) == pytest.approx(-0.1)  # in the hole
    assert square.signed_distance([0.2, 0.0]) == pytest.approx(0.1)
    assert square.contains([0.3, 0.3]) and not square.contains([0.05, 0.0])
    np.testing.assert_array_equal(square.contains(np.array([[0.3, 0.3], [2, 2]])), [True, False])


@settings(max_examples=200, deadline=None)
@given(x=st.floats(-1, 1), y=st.floats(-1, 1), yaw=st.floats(-math.pi, math.pi))
def test_rectangle_distance_agrees_with_the_frame_of_the_rectangle(x, y, yaw):
    poly = rectangle([0.1, -0.2], [0.4, 0.3], yaw)
    d = Region("r", (poly,)).signed_distance([x, y])
    c, s = math.cos(yaw), math.sin(yaw)
    local = np.array([[c, s], [-s, c]]) @ (np.array([x, y]) - [0.1, -0.2])
    q = np.abs(local) - [0.2, 0.15]
    expected = -(np.linalg.norm(np.maximum(q, 0)) + min(max(q[0], q[1]), 0.0))
    assert d == pytest.approx(expected, abs=1e-9)


def test_regions_of_the_scene(scenario):
    shelf = ShelfPose(0.34, 0.02, math.radians(15))
    right, left = region("table_right", scenario, shelf), region("table_left", scenario, shelf)
    top = region("shelf_top", scenario, shelf)
    assert right.contains([0.3, -0.35]) and not right.contains([0.3, 0.35]) and left.contains([0.3, 0.35])
    assert not right.contains([0.34, -0.05]), "the shelf's footprint is not the right side of the table"
    assert top.contains([0.34, 0.02]) and top.surface_z == pytest.approx(0.87)
    assert right.surface_z == scenario.table.top_z
    # Shelf-relative: the far edge of the shelf top is S's +x.
    far_edge = shelf.to_world([0.095, 0.0])
    assert top.signed_distance(far_edge) == pytest.approx(0.005)
    np.testing.assert_allclose(shelf.to_shelf(far_edge), [0.095, 0.0], atol=1e-12)
    marker = marker_polygon(scenario, shelf)
    assert np.all(top.signed_distance(marker) > 0)


def test_the_papers_tasks_qualify_and_judge_the_right_objects(scenario):
    shelf = ShelfPose.default(scenario)
    tasks = scenario.tasks
    marker_on_table = _truth(scenario, "marker_red", 0.3, 0.35)
    marker_on_shelf = _truth(scenario, "marker_red", 0.3, 0.0, "shelf")
    green_left = _truth(scenario, "teabag_green_1", 0.3, 0.35)
    green_right = _truth(scenario, "teabag_green_1", 0.3, -0.35)
    red_right = _truth(scenario, "teabag_red", 0.3, -0.35)
    book_on_shelf = _truth(scenario, "book_blue", 0.32, 0.0, "shelf")
    book_left = _truth(scenario, "book_blue", 0.32, 0.33)
    assert qualifies(marker_on_table, tasks["T1"]) and not qualifies(green_left, tasks["T1"])
    assert in_task(marker_on_table, tasks["T1"], scenario, shelf)
    assert not satisfies(marker_on_table, tasks["T1"], scenario, shelf)
    assert satisfies(marker_on_shelf, tasks["T1"], scenario, shelf)
    assert qualifies(green_left, tasks["T2"]) and not qualifies(red_right, tasks["T2"])
    assert satisfies(green_right, tasks["T2"], scenario, shelf) and not satisfies(green_left, tasks["T2"], scenario, shelf)
    assert qualifies(red_right, tasks["T4"]) and satisfies(red_right, tasks["T4"], scenario, shelf)
    assert not satisfies(green_right, tasks["T3"], scenario, shelf)
    assert in_task(book_on_shelf, tasks["T5"], scenario, shelf) and not in_task(book_left, tasks["T5"], scenario, shelf)
    assert satisfies(book_left, tasks["T5"], scenario, shelf)
    assert location(book_on_shelf, scenario, shelf) == "shelf" and location(book_left, scenario, shelf) == "table"
    # Verdict distances: 5 cm inside the right half, and "not on the shelf's level" when
    # the object rests on the table below the target.
    assert target_signed_distance(green_right, tasks["T2"], scenario, shelf) > 0.05
    assert target_signed_distance(green_right, tasks["T3"], scenario, shelf) == -math.inf
    # Lifted (held in the hand) or fallen objects are nowhere.
    X_held = marker_on_shelf.X_WO.copy()
    X_held[2, 3] += 0.10
    held = ObjectTruth("marker_red", "marker", "red", X_held)
    assert location(held, scenario, shelf) == "elsewhere"
    assert not satisfies(held, tasks["T1"], scenario, shelf)


@pytest.mark.parametrize("task", [None, "T1", "T2", "T3", "T4", "T5"])
def test_layouts_are_valid_and_prepared_for_the_task(scenario, task):
    lay = scenario.layout
    table = table_polygon(scenario)
    for seed in range(12):
        layout = sample_layout(scenario, np.random.default_rng(seed), task=task, satisfied_share=0.3)
        assert set(layout.poses) == {o.name for o in scenario.objects}
        sx, sy = scenario.shelf.x_range, scenario.shelf.y_range
        assert sx[0] <= layout.shelf.x <= sx[1] and sy[0] <= layout.shelf.y <= sy[1]
        assert abs(math.degrees(layout.shelf.yaw)) <= 20.0
        shelf_outline = shelf_polygon(scenario, layout.shelf)
        marker = marker_polygon(scenario, layout.shelf)
        outlines = {}
        for truth in layout.truths(scenario):
            kind = scenario.kinds[truth.kind]
            X = truth.X_WO
            outline = footprint(kind, X[:2, 3], math.atan2(X[1, 0], X[0, 0]))
            outlines[truth.name] = outline
            support = layout.supports[truth.name]
            assert location(truth, scenario, layout.shelf) == support
            if support == "shelf":
                assert np.all(region("shelf_top", scenario, layout.shelf).signed_distance(outline) >= lay.shelf_margin - 1e-9)
                assert convex_distance(outline, marker) >= lay.shelf_margin - 1e-9
            else:
                assert np.all(Region("t", (table,)).signed_distance(outline) >= lay.table_margin - 1e-9)
                assert convex_distance(outline, shelf_outline) >= lay.shelf_clearance - 1e-9
        names = list(outlines)
        for i, a in enumerate(names):
            for b in names[i + 1 :]:
                assert convex_distance(outlines[a], outlines[b]) >= lay.object_clearance - 1e-9, (a, b)
        if task is not None:
            spec = scenario.tasks[task]
            truths = [t for t in layout.truths(scenario) if qualifies(t, spec)]
            satisfied = [t for t in truths if satisfies(t, spec, scenario, layout.shelf)]
            waiting = [t for t in truths if in_task(t, spec, scenario, layout.shelf) and t not in satisfied]
            assert waiting, f"{task}: no qualifying object left to move"
            assert len(satisfied) == min(round(0.3 * len(truths)), len(truths) - 1)


def test_layouts_are_seeded_and_serialisable(scenario):
    a = sample_layout(scenario, np.random.default_rng(7), task="T3")
    b = sample_layout(scenario, np.random.default_rng(7), task="T3")
    assert a.shelf == b.shelf and all(np.array_equal(a.poses[n], b.poses[n]) for n in a.poses)
    c = Layout.from_json(a.to_json())
    assert c.shelf == a.shelf and all(np.array_equal(a.poses[n], c.poses[n]) for n in a.poses)
    assert dict(c.supports) == dict(a.supports)
    # The shelf moves between layouts.
    shelves = {sample_layout(scenario, np.random.default_rng(s)).shelf for s in range(5)}
    assert len(shelves) == 5


def test_layout_subsets_and_errors(scenario):
    layout = sample_layout(scenario, np.random.default_rng(0), objects=["marker_red", "book_blue"])
    assert list(layout.poses) == ["marker_red", "book_blue"]
    with pytest.raises(ValueError, match="qualifies"):
        sample_layout(scenario, np.random.default_rng(0), task="T2", objects=["marker_red"])
    with pytest.raises(ValueError, match="unknown task"):
        sample_layout(scenario, np.random.default_rng(0), task="T9")
    crowded = load_scenario(overrides="layout: {object_clearance: 0.19, restarts: 2, attempts_per_object: 64}")
    with pytest.raises(LayoutError, match="no layout"):
        sample_layout(crowded, np.random.default_rng(0))


def test_tasks_and_layout_do_not_need_drake():
    import subprocess
    import sys

    code = ("import executor.world.tasks, executor.world.layout, sys; "
            "print(any(m.startswith('pydrake') for m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True)
    assert out.stdout.strip() == "False"
