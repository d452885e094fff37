"""Objects told from the fixtures by depth and the fixtures' known geometry, with no frame
of the scene's fixtures: ray-cast scenes where every pixel's truth is known."""

import dataclasses
import math

import numpy as np
import pytest

from perception.fixtures import FixtureParams, Fixtures
from perception.pipeline import EmptyTable, Perceiver
from tests.perception.raycast_scenes import (
    HUES,
    SHELF,
    TABLE,
    TABLE_RGB,
    Box,
    Lying,
    Shelf,
    Upright,
    calibration_of,
    overhead_camera,
    render,
)

TEABAG = (0.075, 0.065, 0.02)
STAND = Shelf(0.34, 0.02, math.radians(12.0))


@pytest.fixture(scope="module")
def camera():
    return overhead_camera(fov_y=math.radians(40.0), centre=(0.34, 0.0))


@pytest.fixture(scope="module")
def calibration(camera):
    return calibration_of(camera)


def located(state, box) -> tuple[object, float]:
    belief = min(state.beliefs, key=lambda b: np.hypot(*(b["location"] - (box.x, box.y))))
    return belief, float(np.hypot(*(belief["location"] - (box.x, box.y))))


def shelf_side_point(shelf: Shelf, along_y: float, gap: float) -> tuple[float, float]:
    """A point `gap` beyond the shelf's +x side (its far edge), `along_y` along it, in W."""
    c, s = math.cos(shelf.yaw), math.sin(shelf.yaw)
    x_s, y_s = 0.5 * SHELF.size[0] + gap, along_y
    return shelf.x + c * x_s - s * y_s, shelf.y + s * x_s + c * y_s


def test_the_fixtures_alone_give_an_empty_mask_even_with_the_shelf_pose_off_by_the_margin(camera, calibration):
    _, depth = render(camera, (), STAND)
    fixtures = Fixtures(calibration)
    pose = (STAND.x, STAND.y, STAND.yaw)
    assert not fixtures.object_mask(depth, pose).any()
    # The box's margin absorbs a pose error of its size (the marker's is a tenth of it) ...
    off = (STAND.x + 0.002, STAND.y, STAND.yaw + math.radians(0.2))
    assert not fixtures.object_mask(depth, off).any()
    # ... and no more: 8 mm off, slivers of the shelf's top stand out along its edges.
    assert fixtures.object_mask(depth, (STAND.x + 0.008, STAND.y, STAND.yaw)).any()
    # Without the shelf's pose its top is all "risen": the caller has to say so.
    assert np.count_nonzero(fixtures.object_mask(depth, None)) > 20000


def test_an_object_against_the_shelf_side_is_found_and_said_to_be_partly_hidden(camera, calibration):
    x, y = shelf_side_point(STAND, 0.04, 0.0005)
    c, s = math.cos(STAND.yaw), math.sin(STAND.yaw)
    # Its centre half a tea bag beyond the side, turned with the shelf: it touches it.
    tea = Box(x + c * 0.0375, y + s * 0.0375, TEABAG, yaw=STAND.yaw, hue=HUES["green"])
    state = Perceiver(calibration).perceive(*render(camera, [tea], STAND))
    (belief,) = state.beliefs
    # The camera sees the shelf's top overhang the object's near edge: the footprint is
    # cut there, so it is placed a few millimetres outwards, and perception says why.
    _, error = located(state, tea)
    assert 0.001 < error < 0.008
    assert belief["width"][0] < 0.075 * 2 / math.sqrt(3)
    assert any(issue.startswith(f"belief {belief.id} ") and "partly hidden" in issue for issue in state.issues)
    assert not belief.merged
    np.testing.assert_allclose(belief.top_height, 0.02, atol=0.002)


def test_an_object_beside_a_shelf_wall_seen_in_perspective(calibration):
    # A camera far to the side sees the shelf's outer wall in perspective: the wall is
    # the shelf, the bottle standing in front of it (on the table) is an object.
    camera = overhead_camera(fov_y=math.radians(40.0), centre=(0.34, -0.35))
    calibration = calibration_of(camera)
    shelf = Shelf(0.34, -0.05, 0.0)
    bottle = Upright(0.34, -0.05 - 0.15 - 0.026, 0.021, 0.075)
    state = Perceiver(calibration).perceive(*render(camera, [bottle], shelf))
    (belief,) = state.beliefs
    _, error = located(state, bottle)
    assert error < 0.0015
    assert belief["width"][0] == pytest.approx(0.042, abs=0.002)
    # Without it, nothing but the fixtures: the wall seen from the side is no object.
    assert len(Perceiver(calibration).perceive(*render(camera, (), shelf))) == 0


def test_a_flat_table_coloured_object_is_found_by_depth_alone(camera, calibration):
    # A tea bag the very colour of the table: no colour tells it, its 2 cm rise does.
    tea = Box(0.22, -0.28, TEABAG, yaw=0.3, rgb=TABLE_RGB)
    marker = Lying(0.45, 0.30, 0.009, 0.135, yaw=0.9, hue=HUES["red"])
    rgb, depth = render(camera, [tea, marker], STAND)
    state = Perceiver(calibration).perceive(rgb, depth)
    assert len(state) == 2 and state.issues == ()
    for thing in (tea, marker):
        _, error = located(state, thing)
        assert error < 0.0015
    tea_belief, _ = located(state, tea)
    assert tea_belief["corners"][0] == 4
    # From colour alone (no depth) only the saturated marker shows.
    (seen,) = Perceiver(calibration).perceive(rgb).beliefs
    assert np.hypot(*(seen["location"] - (marker.x, marker.y))) < 0.01


def test_the_robot_beyond_the_table_is_no_object(camera, calibration):
    # The torso rises above the table's plane, but not over the table top.
    # The torso rises 25 cm above the table, 5 mm beyond its edge.
    torso = Box(TABLE.centre[0] - 0.5 * TABLE.size[0] - 0.0475, 0.0, (0.085, 0.34, 1.0), hue=HUES["blue"], base=-0.75)
    tea = Box(0.18, -0.25, TEABAG, hue=HUES["red"])
    rgb, depth = render(camera, [torso, tea], STAND)
    state = Perceiver(calibration).perceive(rgb, depth)
    assert len(state) == 1
    assert located(state, tea)[1] < 0.0015
    # Without the table top's outline the torso would be taken for something on the table.
    unbounded = Perceiver(dataclasses.replace(calibration, table=None)).perceive(rgb, depth)
    assert len(unbounded) == 2


def test_a_tall_object_at_the_table_edge_keeps_its_colour(camera, calibration):
    # Seen in perspective, its top lies beyond the table's far edge in the image, where
    # the frame is not converted to HSV; its sides, down to its foot, give the hue.
    tall = Box(0.57, -0.20, (0.04, 0.04, 0.30), hue=HUES["blue"])
    state = Perceiver(calibration).perceive(*render(camera, [tall], STAND))
    (belief,) = state.beliefs
    assert located(state, tall)[1] < 0.0015
    assert int(np.argmax(belief["hue"])) == int(HUES["blue"] * 16 // 180) and belief["hue"].max() > 0.95


def test_noise_makes_no_objects(camera, calibration):
    things = [Box(0.22, -0.28, TEABAG, hue=HUES["yellow"]), Upright(0.45, 0.25, 0.021, 0.075)]
    state = Perceiver(calibration).perceive(*render(camera, things, STAND, noise=3.0, depth_noise=0.0015, seed=4))
    assert len(state) == 2
    for thing in things:
        assert located(state, thing)[1] < 0.002


def test_a_tilted_table_needs_the_empty_table_capture(camera, calibration):
    # The table top falls 1.2 cm across its depth: the calibrated plane is off by up to
    # 6 mm at its edges, so part of the bare table rises above it ...
    tilt = -0.024
    empty_rgb, empty_depth = render(camera, (), None, tilt=tilt)
    tea = Box(0.34, -0.25, TEABAG, hue=HUES["green"])
    rgb, depth = render(camera, [tea], STAND, tilt=tilt)
    plain = Perceiver(calibration, params=_rise(0.004))
    assert len(plain.perceive(rgb, depth)) > 1
    # ... which a capture of the empty table, taken once at calibration, measures.
    perceiver = Perceiver(calibration, empty_table=EmptyTable(empty_rgb, empty_depth), params=_rise(0.004))
    assert perceiver.background == "empty_table_capture" and plain.background == "none"
    state = perceiver.perceive(rgb, depth)
    assert len(state) == 1
    assert located(state, tea)[1] < 0.002


def test_without_depth_the_empty_table_colour_finds_a_grey_object(camera, calibration):
    empty_rgb, empty_depth = render(camera, (), None)
    grey = Box(0.22, -0.28, TEABAG, rgb=(90, 90, 90))
    rgb, _ = render(camera, [grey], STAND)
    assert len(Perceiver(calibration).perceive(rgb)) == 0
    state = Perceiver(calibration, empty_table=EmptyTable(empty_rgb, empty_depth)).perceive(rgb)
    assert len(state) == 1
    # Its top is placed on the table plane without depth: a centimetre out, as expected.
    assert located(state, grey)[1] < 0.012


def test_a_partly_covered_marker_keeps_the_shelf_where_it_was_seen_whole(camera, calibration):
    # A bottle standing on the marker's end covers a third of it.
    c, s = math.cos(STAND.yaw), math.sin(STAND.yaw)
    x_s, y_s = 0.07, 0.04
    bottle = Upright(STAND.x + c * x_s - s * y_s, STAND.y + s * x_s + c * y_s, 0.021, 0.075, base=0.12)
    clear = render(camera, (), STAND)
    covered = render(camera, [bottle], STAND)
    truth = (STAND.x, STAND.y, STAND.yaw)
    alone = Perceiver(calibration).perceive(*covered)
    assert any("marker is only partly visible" in issue for issue in alone.issues)
    perceiver = Perceiver(calibration)
    first = perceiver.perceive(*clear)
    later = perceiver.perceive(*covered)
    assert later.landmarks["shelf"] == first.landmarks["shelf"]
    assert later.landmarks["shelf"] == pytest.approx(truth, abs=0.001)
    assert not any("marker" in issue for issue in later.issues)
    # The shelf moved since (the marker's visible part is elsewhere): not remembered.
    moved = Shelf(STAND.x + 0.03, STAND.y, STAND.yaw)
    bottle_moved = dataclasses.replace(bottle, x=bottle.x + 0.03)
    elsewhere = perceiver.perceive(*render(camera, [bottle_moved], moved))
    assert any("marker is only partly visible" in issue for issue in elsewhere.issues)
    assert elsewhere.landmarks["shelf"][0] == pytest.approx(moved.x, abs=0.01)


def test_parameters_are_checked_with_the_value_quoted():
    with pytest.raises(ValueError, match="rise_m=0.0 must be > 0"):
        FixtureParams(rise_m=0.0)
    with pytest.raises(ValueError, match="shelf_margin_m=-0.001"):
        FixtureParams(shelf_margin_m=-0.001)


def _rise(rise_m: float):
    from perception.pipeline import PerceptionParams

    return PerceptionParams(fixtures=FixtureParams(rise_m=rise_m))
