"""The metric features: footprint rasterisation, moment ellipse, simplified polygon, hue."""

import math

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from perception.features import (
    FeatureParams,
    PixelGeometry,
    ellipse_of_moments,
    footprint_mask,
    hue_histogram,
    polygon_shape,
    shape_features,
)
from tests.perception.raycast_scenes import HUES, TABLE_Z, calibration_of, overhead_camera, rectangle, rgb_of_hue

PIXEL = 0.0015  # about the overhead camera's pixel on the table (m)


def pixel_centres_inside(corners: np.ndarray, spacing: float, phase: tuple[float, float]) -> np.ndarray:
    """The centres of a square pixel lattice (pitch `spacing`) that fall inside a convex
    polygon: what a camera looking straight down samples of a footprint."""
    lo, hi = corners.min(axis=0) - spacing, corners.max(axis=0) + spacing
    xs = np.arange(lo[0], hi[0], spacing) + phase[0] * spacing
    ys = np.arange(lo[1], hi[1], spacing) + phase[1] * spacing
    P = np.array([(x, y) for y in ys for x in xs])
    inside = np.ones(len(P), bool)
    for a, b in zip(corners, np.roll(corners, -1, axis=0)):
        edge, rel = b - a, P - a
        inside &= edge[0] * rel[:, 1] - edge[1] * rel[:, 0] >= 0
    return P[inside]


def test_polygon_shape_of_exact_footprints():
    box = polygon_shape(rectangle((0.4, -0.1), (0.075, 0.065), math.radians(30)))
    # The moment ellipse of an a x b rectangle has axes 2a/sqrt(3) and 2b/sqrt(3).
    assert box.width == pytest.approx(2 * 0.065 / math.sqrt(3), rel=1e-6)
    assert box.height == pytest.approx(2 * 0.075 / math.sqrt(3), rel=1e-6)
    assert box.area == pytest.approx(0.075 * 0.065, rel=1e-6)
    assert box.axis_angle == pytest.approx(math.radians(30), abs=1e-6)
    np.testing.assert_allclose(box.centroid, [0.4, -0.1], atol=1e-9)
    angles = np.linspace(0, 2 * math.pi, 256, endpoint=False)
    disc = polygon_shape(0.021 * np.column_stack([np.cos(angles), np.sin(angles)]))
    assert disc.width == pytest.approx(0.042, rel=1e-3) and disc.height == pytest.approx(0.042, rel=1e-3)


def test_ellipse_of_moments_of_a_drawn_ellipse():
    mask = np.zeros((300, 300), np.uint8)
    cv2.ellipse(mask, (150, 150), (100, 40), 25.0, 0, 360, 1, thickness=cv2.FILLED)
    minor, major, angle = ellipse_of_moments(cv2.moments(mask, binaryImage=True))
    # A filled pixel ellipse reaches half a pixel beyond its nominal axes.
    assert (minor, major) == pytest.approx((81.0, 201.0), abs=0.3)
    assert angle == pytest.approx(math.radians(25.0), abs=0.005)


@pytest.mark.parametrize("yaw_deg", [0.0, 17.0, 45.0, 71.0, -33.0])
def test_a_sampled_tea_bag_footprint_gives_its_exact_percepts(yaw_deg):
    corners = rectangle((0.30, 0.12), (0.075, 0.065), math.radians(yaw_deg))
    ideal = polygon_shape(corners)
    points = pixel_centres_inside(corners, PIXEL, (0.3, 0.7))
    params = FeatureParams()
    mask, origin = footprint_mask(points, params.cell_m, PIXEL)
    shape = shape_features(mask, origin, params.cell_m, params)
    assert shape.corners == 4
    # The pixel centres alone (no walls seen in perspective, as a render has) sit half a
    # pixel inside the edge, which the rasterisation makes up for within a pixel.
    assert shape.width == pytest.approx(ideal.width, abs=0.0015)
    assert shape.height == pytest.approx(ideal.height, abs=0.0015)
    # The polygon is drawn around the footprint's hull: about its area or a little more.
    assert 0.97 * ideal.area < shape.area < 1.08 * ideal.area
    np.testing.assert_allclose(shape.centroid, [0.30, 0.12], atol=4e-4)
    # The major axis is the 7.5 cm side, up to the axis' sign.
    assert abs(math.remainder(shape.axis_angle - math.radians(yaw_deg), math.pi)) < math.radians(1.0)


def test_a_sampled_disc_has_eight_corners_and_a_marker_four():
    angles = np.linspace(0, 2 * math.pi, 128, endpoint=False)
    disc = np.column_stack([0.4 + 0.021 * np.cos(angles), 0.021 * np.sin(angles)])
    marker = rectangle((0.3, -0.2), (0.135, 0.018), math.radians(62.0))
    params = FeatureParams()
    corners = []
    for outline in (disc, marker):
        mask, origin = footprint_mask(pixel_centres_inside(outline, PIXEL, (0.5, 0.5)), params.cell_m, PIXEL)
        corners.append(shape_features(mask, origin, params.cell_m, params).corners)
    assert corners == [8, 4]


@settings(max_examples=25, deadline=None)
@given(
    yaw=st.floats(-math.pi, math.pi),
    # Phases away from 0 and 1, where pixel centres would fall exactly on the edges.
    phase_x=st.floats(0.05, 0.95),
    phase_y=st.floats(0.05, 0.95),
)
def test_box_percepts_do_not_depend_on_pose(yaw, phase_x, phase_y):
    corners = rectangle((0.25, 0.05), (0.13, 0.085), yaw)
    ideal = polygon_shape(corners)
    params = FeatureParams()
    mask, origin = footprint_mask(pixel_centres_inside(corners, PIXEL, (phase_x, phase_y)), params.cell_m, PIXEL)
    shape = shape_features(mask, origin, params.cell_m, params)
    assert shape.corners == 4
    # A side sampled at pixel centres errs by less than a pixel, and the ellipse's axes are
    # 2/sqrt(3) times the sides: that is the bound (a box turned half a degree: 1.55 mm).
    bound = 2 / math.sqrt(3) * PIXEL
    assert abs(shape.width - ideal.width) < bound and abs(shape.height - ideal.height) < bound
    assert 0.97 * ideal.area < shape.area < 1.08 * ideal.area


def test_hue_histogram_peaks_in_the_colours_bin_and_ignores_grey():
    hsv = np.zeros((20, 30, 3), np.uint8)
    hsv[:, :20] = (int(round(HUES["green"])), 220, 210)
    hsv[:, 20:] = (100, 10, 200)  # grey (no saturation): its hue is noise
    mask = np.ones((20, 30), bool)
    hist = hue_histogram(hsv, mask, 16)
    assert hist.sum() == pytest.approx(1.0)
    assert hist[int(HUES["green"] * 16 // 180)] == pytest.approx(1.0)
    grey = hsv.copy()
    grey[:] = (100, 10, 200)
    assert hue_histogram(grey, mask, 16)[100 * 16 // 180] == pytest.approx(1.0)
    assert hue_histogram(hsv, np.zeros((20, 30), bool), 16) == pytest.approx(np.full(16, 1 / 16))


@pytest.mark.parametrize("name", list(HUES))
def test_every_object_colour_peaks_in_its_own_bin(name):
    rgb = np.tile(rgb_of_hue(HUES[name]).astype(np.uint8), (8, 8, 1))
    hist = hue_histogram(cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV), np.ones((8, 8), bool), 16)
    assert int(np.argmax(hist)) == int(HUES[name] * 16 // 180)


def test_pixel_geometry_agrees_with_the_calibration():
    calibration = calibration_of(overhead_camera(fov_y=math.radians(40.0), centre=(0.34, 0.0)))
    geometry = PixelGeometry.from_calibration(calibration)
    rng = np.random.default_rng(0)
    rows, cols = rng.integers(0, 480, 40), rng.integers(0, 640, 40)
    heights = rng.uniform(0.0, 0.2, 40)
    flat = rows * 640 + cols
    expected = calibration.correct_for_height(calibration.table_point(np.column_stack([cols, rows])), heights)
    np.testing.assert_allclose(geometry.points(flat, heights), expected, atol=1e-6)
    depth = calibration.table_depth_image() * (1.0 - np.float32(0.05) / np.float32(calibration.camera_height))
    depth[0, 0] = np.inf
    h = geometry.heights(depth, np.array([0, 1, 640 * 240 + 320]))
    assert np.isnan(h[0])
    np.testing.assert_allclose(h[1:], 0.05, atol=1e-6)
    assert calibration.table_z == TABLE_Z


def test_feature_parameters_are_checked():
    with pytest.raises(ValueError, match="cell_m=0.1 must lie in"):
        FeatureParams(cell_m=0.1)
    with pytest.raises(ValueError, match="polygon_area_tolerance=1.5"):
        FeatureParams(polygon_area_tolerance=1.5)
