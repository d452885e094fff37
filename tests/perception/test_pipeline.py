"""The whole pipeline on scenes with known answers: flat shapes drawn with OpenCV through
the calibration (colour alone), and ray-cast scenes where perspective and depth matter.
The pipeline gets the calibration and each scene's frames, nothing else."""

import dataclasses
import math

import cv2
import numpy as np
import pytest

from perception.calibration import world_to_shelf
from perception.features import ellipse_of_moments, polygon_shape
from perception.percepts import BASE_PERCEPTS
from perception.pipeline import Perceiver, PerceptionParams
from tests.perception.raycast_scenes import (
    HUES,
    Box,
    Lying,
    Shelf,
    Upright,
    calibration_of,
    draw_polygons,
    drawn_background,
    overhead_camera,
    rectangle,
    render,
    rgb_of_hue,
)

TEABAG = (0.075, 0.065)
SHELF = Shelf(0.34, 0.02, math.radians(12.0))


@pytest.fixture(scope="module")
def camera():
    return overhead_camera(fov_y=math.radians(40.0), centre=(0.34, 0.0))


@pytest.fixture(scope="module")
def calibration(camera):
    return calibration_of(camera)


def bin_of(colour: str) -> int:
    return int(HUES[colour] * 16 // 180)


def drawn_ellipse(calibration, corners) -> tuple[float, float]:
    """The moment ellipse's axes (m) of the pixels cv2.fillPoly paints for a flat polygon:
    the exact answer for what the image shows (fillPoly paints a little more than the
    pixels whose centres are inside, about half a pixel all round)."""
    mask = draw_polygons(np.zeros((480, 640, 3), np.uint8), calibration, [(corners, (255, 255, 255))])[:, :, 0]
    moments = cv2.moments(mask, binaryImage=True)
    # Each pixel is a unit square, not a point: its own variance 1/12 adds to the region's.
    for key in ("mu20", "mu02"):
        moments[key] += moments["m00"] / 12.0
    minor, major, _ = ellipse_of_moments(moments)
    return minor * calibration.pixel_size(), major * calibration.pixel_size()


def nearest(state, xy):
    return min(state.beliefs, key=lambda b: np.hypot(*(b.values["location"] - xy)))


def test_flat_shapes_drawn_through_the_homography(calibration):
    objects = [
        ((0.22, -0.30), TEABAG, 0.4, "green"),
        ((0.47, 0.28), (0.13, 0.085), -1.1, "blue"),
        ((0.20, 0.25), (0.135, 0.018), 2.0, "red"),
    ]
    image = drawn_background(calibration, SHELF)
    draw_polygons(image, calibration, [(rectangle(c, s, yaw), rgb_of_hue(HUES[col])) for c, s, yaw, col in objects])
    # Without depth, the objects are the saturated pixels over the table.
    state = Perceiver(calibration).perceive(image, time=2.5)
    assert len(state) == 3 and state.time == 2.5 and state.issues == ()
    x, y, yaw = state.landmarks["shelf"]
    assert (x, y) == pytest.approx((SHELF.x, SHELF.y), abs=0.001)
    # cv2.fillPoly's pixel rule tilts a drawn strip by up to 0.3 degrees (a ray-cast
    # marker gives the yaw within 0.15 degrees, below).
    assert yaw == pytest.approx(SHELF.yaw, abs=math.radians(0.5))
    for centre, size, angle, colour in objects:
        belief = nearest(state, centre)
        drawn = drawn_ellipse(calibration, rectangle(centre, size, angle))
        assert np.hypot(*(belief["location"] - centre)) < 0.001
        # Within 1.3 pixels (2 mm) of what the image shows.
        assert belief["width"][0] == pytest.approx(drawn[0], abs=0.002)
        assert belief["height"][0] == pytest.approx(drawn[1], abs=0.002)
        assert belief["corners"][0] == 4
        assert int(np.argmax(belief["hue"])) == bin_of(colour) and belief["hue"].max() > 0.95
        np.testing.assert_allclose(belief["shelf_location"], world_to_shelf(state.landmarks["shelf"], belief["location"]))
        # A near-square tea bag's axis is poorly defined by its moments; a book's is not.
        tolerance = math.radians(1.5 if max(size) > 1.3 * min(size) else 5.0)
        assert abs(math.remainder(belief.axis_angle - angle, math.pi)) < tolerance
        assert belief.top_height is None and not belief.merged
        assert belief.centroid_px == pytest.approx(tuple(calibration.world_to_pixel([*centre, 0.75])), abs=0.5)
    assert [b.id for b in state] == ["b0", "b1", "b2"]


def test_a_flat_shape_on_the_shelf_is_corrected_for_the_shelf_height(calibration):
    image = drawn_background(calibration, SHELF)
    p_W = np.array([SHELF.x - 0.03, SHELF.y + 0.07])
    draw_polygons(image, calibration, [(rectangle(p_W, TEABAG, 0.2), rgb_of_hue(HUES["yellow"]))], height=0.12)
    (belief,) = Perceiver(calibration).perceive(image).beliefs
    # Without the shelf's height the homography would place it ~1 cm further out.
    assert np.hypot(*(belief["location"] - p_W)) < 0.0005
    assert belief["width"][0] == pytest.approx(polygon_shape(rectangle(p_W, TEABAG, 0.2)).width, abs=0.0015)


def test_perspective_of_a_tall_bottle_needs_depth(camera, calibration):
    bottle = Upright(0.20, -0.36, 0.021, 0.075)
    rgb, depth = render(camera, [bottle], SHELF)
    (with_depth,) = Perceiver(calibration).perceive(rgb, depth).beliefs
    assert np.hypot(*(with_depth["location"] - (bottle.x, bottle.y))) < 0.001
    assert with_depth["width"][0] == pytest.approx(0.042, abs=0.0015)
    assert with_depth["height"][0] == pytest.approx(0.042, abs=0.0015)
    assert with_depth["corners"][0] in (7, 8)
    assert with_depth.top_height == pytest.approx(0.075, abs=0.002)
    # From colour alone its side, seen 0.39 m off the optical axis, drags it outwards.
    (colour_only,) = Perceiver(calibration).perceive(rgb).beliefs
    assert np.hypot(*(colour_only["location"] - (bottle.x, bottle.y))) > 0.01


def test_objects_on_the_shelf_and_lying_down(camera, calibration):
    on_shelf = Box(SHELF.x - 0.02, SHELF.y - 0.06, (*TEABAG, 0.02), yaw=0.5, hue=HUES["green"], base=0.12)
    marker = Lying(0.20, 0.30, 0.009, 0.135, yaw=-0.7, hue=HUES["purple"])
    rgb, depth = render(camera, [on_shelf, marker], SHELF)
    state = Perceiver(calibration).perceive(rgb, depth)
    assert len(state) == 2 and state.issues == ()
    x, y, yaw = state.landmarks["shelf"]
    assert np.hypot(x - SHELF.x, y - SHELF.y) < 0.001
    assert yaw == pytest.approx(SHELF.yaw, abs=math.radians(0.15))
    tea = nearest(state, (on_shelf.x, on_shelf.y))
    assert np.hypot(*(tea["location"] - (on_shelf.x, on_shelf.y))) < 0.001
    assert tea.top_height == pytest.approx(0.14, abs=0.002)
    np.testing.assert_allclose(
        tea["shelf_location"], world_to_shelf((SHELF.x, SHELF.y, SHELF.yaw), (on_shelf.x, on_shelf.y)), atol=0.0015
    )
    lying = nearest(state, (marker.x, marker.y))
    assert np.hypot(*(lying["location"] - (marker.x, marker.y))) < 0.0015
    assert lying["height"][0] == pytest.approx(2 * 0.135 / math.sqrt(3), abs=0.002)
    assert lying["corners"][0] == 4
    assert int(np.argmax(lying["hue"])) == bin_of("purple")
    assert abs(math.remainder(lying.axis_angle - marker.yaw, math.pi)) < math.radians(1.0)


def test_touching_objects_are_split_or_flagged_never_averaged(camera, calibration):
    perceiver = Perceiver(calibration)
    # A red and a yellow tea bag side by side, touching: split by colour.
    red = Box(0.22, -0.25, (*TEABAG, 0.02), hue=HUES["red"])
    yellow = Box(0.22, -0.25 - 0.065, (*TEABAG, 0.02), hue=HUES["yellow"])
    state = perceiver.perceive(*render(camera, [red, yellow], SHELF))
    assert len(state) == 2 and not any(b.merged for b in state)
    for box in (red, yellow):
        assert np.hypot(*(nearest(state, (box.x, box.y))["location"] - (box.x, box.y))) < 0.002
    # Two blue books edge to edge make one rectangle: nothing to cut, too big for one object.
    books = [Box(0.45, y, (0.13, 0.085, 0.025), hue=HUES["blue"]) for y in (0.20, 0.285)]
    state = perceiver.perceive(*render(camera, books, SHELF))
    (belief,) = state.beliefs
    assert belief.merged
    assert any("more than any single object" in issue for issue in state.issues)


def test_grounded_percepts_are_evaluated_on_every_belief(calibration):
    @dataclasses.dataclass
    class GreenConcept:
        id: str = "c1"
        base_percept: str = "hue"

        def evaluate(self, value):
            return int(np.argmax(value) == bin_of("green")), float(value[bin_of("green")])

    image = drawn_background(calibration, SHELF)
    draw_polygons(
        image,
        calibration,
        [
            (rectangle((0.22, -0.3), TEABAG), rgb_of_hue(HUES["green"])),
            (rectangle((0.22, 0.3), TEABAG), rgb_of_hue(HUES["blue"])),
        ],
    )
    state = Perceiver(calibration).perceive(image, concepts=[GreenConcept()])
    by_side = sorted(state.beliefs, key=lambda b: b["location"][1])
    assert by_side[0].grounded["c1"][0] == 1 and by_side[0].grounded["c1"][1] == pytest.approx(1.0)
    assert by_side[1].grounded["c1"] == (0, 0.0)


def test_a_percept_subset_and_a_scene_without_shelf(calibration):
    no_shelf = dataclasses.replace(calibration, shelf=None)
    image = drawn_background(no_shelf)
    draw_polygons(image, no_shelf, [(rectangle((0.3, 0.1), TEABAG), rgb_of_hue(HUES["orange"]))])
    subset = BASE_PERCEPTS.__class__([BASE_PERCEPTS["location"], BASE_PERCEPTS["hue"]])
    (belief,) = Perceiver(no_shelf, percepts=subset).perceive(image).beliefs
    assert set(belief.values) == {"location", "hue"}
    # With a shelf in the calibration but no marker in view, shelf_location is left out.
    state = Perceiver(calibration).perceive(image)
    assert "shelf_location" not in state.beliefs[0].values
    assert state.landmarks == {}
    assert any("shelf marker not found" in issue for issue in state.issues)


def test_parameters_are_checked():
    with pytest.raises(ValueError, match="max_object_area_m2"):
        PerceptionParams(min_object_area_m2=0.02, max_object_area_m2=0.01)


def test_a_concept_library_is_evaluated_on_perceived_beliefs(calibration):
    from learning import ConceptLibrary, GoalLearner
    from learning.synthetic import make_demonstrations

    library = ConceptLibrary()
    GoalLearner().fit(make_demonstrations("T2", seed=0)).ground(library)
    where = next(c for c in library if c.base_percept == "location" and c.role == "expectation")
    prototype = np.asarray(where.model.mean_, dtype=float)
    image = drawn_background(calibration, SHELF)
    draw_polygons(image, calibration, [(rectangle(prototype, TEABAG, 0.3), rgb_of_hue(HUES["green"]))])
    (belief,) = Perceiver(calibration).perceive(image, concepts=library).beliefs
    assert set(belief.grounded) == {c.id for c in library if c.base_percept in belief.values}
    assert belief.grounded[where.id][0] == 1 and belief.grounded[where.id][1] > 0.9
    assert all(value in (0, 1) and 0.0 <= activation <= 1.0 for value, activation in belief.grounded.values())


def test_something_high_above_the_table_is_no_object(camera, calibration):
    # A box hanging 30 cm above the table (the robot's hand, say) next to a tea bag.
    hand = Box(0.30, 0.20, (0.06, 0.10, 0.06), hue=HUES["blue"], base=0.30)
    tea = Box(0.25, -0.20, (*TEABAG, 0.02), hue=HUES["green"])
    state = Perceiver(calibration).perceive(*render(camera, [hand, tea], SHELF))
    (belief,) = state.beliefs
    assert np.hypot(*(belief["location"] - (tea.x, tea.y))) < 0.001
    assert any("0.36 m above the table" in issue and "left out" in issue for issue in state.issues)
