"""Perception on frames rendered by the simulated world (Drake, VTK): objects found, in
the right place, with the right shape and colour; and the perception-report command."""

import json
import math

import numpy as np
import pytest

from executor.cli import main
from executor.experiments import perception_truth
from executor.world.camera import empty_table_capture, make_perceiver, match_beliefs, opencv_hue
from executor.world.diagram import build_world
from executor.world.layout import sample_layout
from executor.world.scenario import load_scenario
from perception.features import polygon_shape

REQUIRED = (
    "scenes",
    "objects",
    "recall_all",
    "recall",
    "precision",
    "location_error_median_m",
    "location_error_p95_m",
    "size_error_median_m",
    "teabag_four_corners_rate",
    "hue_peak_accuracy",
    "frame_ms_median",
)


@pytest.fixture(scope="module")
def scenario():
    return load_scenario()


@pytest.fixture(scope="module")
def world(scenario):
    return build_world(scenario)


@pytest.fixture(scope="module")
def scenes(world, scenario):
    """Three seeded layouts: (layout, state) each."""
    out = []
    context = world.create_context()
    for seed in (11, 12, 13):
        layout = sample_layout(scenario, np.random.default_rng(seed))
        world.apply_layout(context, layout)
        perceiver = make_perceiver(world)
        out.append((layout, perceiver.perceive(*world.render(context))))
    return out


@pytest.fixture(scope="module")
def contact_scenes(world, scenario):
    """Seeded layouts with an object slid against the shelf's side and two slid together:
    (layout, contacts, visibility, state) each."""
    out = []
    context = world.create_context()
    rng = np.random.default_rng(7)
    for seed in range(21, 27):
        layout, contacts = perception_truth.with_contacts(
            scenario, sample_layout(scenario, np.random.default_rng(seed)), rng, share=1.0
        )
        world.apply_layout(context, layout)
        rgb, depth = world.render(context)
        shares = perception_truth.visible_shares(world, context, world.camera_model(), world.render_labels(context), depth)
        out.append((layout, contacts, shares, make_perceiver(world).perceive(rgb, depth)))
    return out


def test_every_object_is_found_within_a_centimetre(scenes, scenario):
    errors, offsets = [], []
    for layout, state in scenes:
        truths = {name: np.asarray(X)[:2, 3] for name, X in layout.poses.items()}
        matches = match_beliefs(state.beliefs, truths)
        assert len(state) == len(truths) == len(matches), state.issues
        assert not any(b.merged for b in state)
        for belief_id, name in matches.items():
            offset = state.belief(belief_id)["location"] - truths[name]
            offsets.append(offset)
            errors.append(float(np.hypot(*offset)))
    assert max(errors) < 0.01
    assert np.median(errors) < 0.002
    # No systematic offset: the calibration gets the renderer's pixel convention right.
    assert np.linalg.norm(np.mean(offsets, axis=0)) < 0.0004


def test_shape_colour_height_and_shelf(scenes, scenario):
    for layout, state in scenes:
        x, y, yaw = state.landmarks["shelf"]
        assert math.hypot(x - layout.shelf.x, y - layout.shelf.y) < 0.003
        assert abs(math.remainder(yaw - layout.shelf.yaw, 2 * math.pi)) < math.radians(0.5)
        truths = {name: np.asarray(X)[:2, 3] for name, X in layout.poses.items()}
        # An object partly hidden behind the shelf's edge has a cut footprint (and says so).
        hidden = {issue.split()[1] for issue in state.issues if "partly hidden" in issue}
        for belief_id, name in match_beliefs(state.beliefs, truths).items():
            if belief_id in hidden:
                continue
            belief, spec = state.belief(belief_id), scenario.object(name)
            kind = scenario.kinds[spec.kind]
            X = np.asarray(layout.poses[name])
            ideal = polygon_shape(perception_truth.footprint_polygon(kind, X))
            assert belief["width"][0] == pytest.approx(ideal.width, abs=0.003), name
            assert belief["height"][0] == pytest.approx(ideal.height, abs=0.003), name
            assert belief["corners"][0] in ((7, 8) if kind.shape == "cylinder_z" else (4,)), name
            hue_bin = int(opencv_hue(scenario.colours[spec.colour]) * 16 // 180)
            assert int(np.argmax(belief["hue"])) == hue_bin, name
            top = X[2, 3] + 0.5 * kind.size[2] - scenario.table.top_z
            assert belief.top_height == pytest.approx(top, abs=0.003), name
            np.testing.assert_allclose(belief["shelf_location"], layout.shelf.to_shelf(X[:2, 3]), atol=0.006)


def test_objects_against_the_shelf_and_touching_each_other(contact_scenes, scenario):
    against, touching, hidden = 0, 0, 0
    for layout, contacts, shares, state in contact_scenes:
        truths = {name: np.asarray(X)[:2, 3] for name, X in layout.poses.items()}
        matches = {name: b for b, name in match_beliefs(state.beliefs, truths).items()}
        # Only objects: the shelf's top and sides are never a belief of their own.
        assert len(state) == len(matches), state.issues
        for name, other in contacts.items():
            share = shares[name].share
            belief = state.belief(matches[name])
            error = float(np.hypot(*(belief["location"] - truths[name])))
            if other == "shelf":
                against += 1
                hidden += share < 0.99
                # The overhang of the shelf's top hides a band along its side (wider
                # further from the camera's nadir); what shows is found and placed.
                assert share < 0.5 or error < 0.015, (name, share, error)
                assert share < 0.99 or error < 0.002, (name, share, error)
            else:
                touching += 1
                # Split by colour or at the neck between them, never averaged.
                assert not belief.merged and error < 0.004, (name, other, error, state.issues)
    assert against >= 5 and touching >= 10 and hidden >= 3


def test_the_renderer_puts_pixel_centres_where_the_calibration_says(world, scenario):
    # World.camera_model() follows OpenCV's pixel convention: a rendered top face's pixels
    # centre where the model projects it (Drake's intrinsics alone are half a pixel off).
    context = world.create_context()
    layout = sample_layout(scenario, np.random.default_rng(5))
    world.apply_layout(context, layout)
    _, depth = world.render(context)
    labels = world.render_labels(context)
    camera = world.camera_model()
    shifts = []
    for name, X in world.object_poses(context).items():
        if scenario.kinds[scenario.object(name).kind].shape != "box":
            continue
        top = X.translation() + [0.0, 0.0, 0.5 * scenario.kinds[scenario.object(name).kind].size[2]]
        rows, cols = np.nonzero((labels == world.object_label(name)) & (np.abs(depth - camera.depth_of(top)) < 1e-4))
        shifts.append(camera.project(top) - [cols.mean(), rows.mean()])
    np.testing.assert_allclose(np.mean(shifts, axis=0), 0.0, atol=0.1)  # a half-pixel slip fails


def test_perception_report_writes_the_figures(tmp_path, capsys):
    out = tmp_path / "report"
    assert main(["perception-report", "--scenes", "2", "--seed", "3", "--out", str(out)]) == 0
    summary = json.loads((out / "perception.json").read_text())
    for key in REQUIRED:
        assert summary[key] is not None, key
    assert summary["scenes"] == 2 and summary["objects"] == 2 * len(load_scenario().objects)
    assert summary["recall_all"] == 1.0 and summary["precision"] == 1.0
    assert summary["background"] == "none"
    assert set(summary["by_visibility"]) == {"100%", "50-100%", "under 50%"}
    assert sum(b["objects"] for b in summary["by_visibility"].values()) == summary["objects_in_view"]
    assert summary["location_error_p95_m"] < 0.015
    assert summary["noise"]["width"]["eps"] == 0.008
    assert (out / "calibration.json").is_file()
    table = capsys.readouterr().out
    assert "location_error_median_m" in table and "suggested eps" in table


def test_the_report_with_an_empty_table_capture(tmp_path, world, scenario):
    # The capture is of the bare table: where the shelf stands in every scene, the table.
    capture = empty_table_capture(world)
    camera = world.camera_model()
    centre = np.r_[scenario.shelf.default_pose[:2], scenario.table.top_z]
    u, v = np.round(camera.project(centre)).astype(int)
    assert capture.depth[v, u] == pytest.approx(camera.depth_of(centre), abs=1e-4)
    out = tmp_path / "report"
    assert main(["perception-report", "--scenes", "1", "--seed", "3", "--empty-table", "--out", str(out)]) == 0
    summary = json.loads((out / "perception.json").read_text())
    assert summary["background"] == "empty_table_capture" and summary["recall_all"] == 1.0


def test_perception_report_refuses_bad_options(tmp_path, capsys):
    assert main(["perception-report", "--scenes", "0", "--out", str(tmp_path)]) == 2
    assert "--scenes 0 must be at least 1" in capsys.readouterr().err
