"""Blobs, splitting touching objects, the shelf marker: on masks of images drawn with
OpenCV, where every pixel is known (the object mask from depth is tested in
test_fixtures.py)."""

import cv2
import numpy as np
import pytest

from perception.segmentation import (
    SegmentationParams,
    colour_foreground,
    find_marker,
    segment,
)
from tests.perception.raycast_scenes import HUES, MARKER_HUE, TABLE_RGB, rgb_of_hue

H, W = 240, 320


def background() -> np.ndarray:
    image = np.empty((H, W, 3), np.uint8)
    image[:] = TABLE_RGB
    return image


def colour(name: str) -> tuple[int, int, int]:
    return tuple(int(v) for v in rgb_of_hue(HUES[name]))


def blobs_of(image: np.ndarray, params: SegmentationParams = SegmentationParams()):
    hsv = cv2.cvtColor(image, cv2.COLOR_RGB2HSV)
    return segment(colour_foreground(image, background(), params=params), hsv, params=params)


def test_one_drawn_box_is_one_blob_of_exactly_its_pixels():
    image = background()
    cv2.rectangle(image, (50, 40), (89, 99), colour("green"), thickness=cv2.FILLED)
    (blob,) = blobs_of(image)
    assert blob.bbox == (50, 40, 40, 60)
    assert blob.area_px == 40 * 60
    assert not blob.merged and not blob.split and blob.notches == 0


def test_specks_are_removed_and_holes_filled():
    image = background()
    cv2.circle(image, (160, 120), 30, colour("blue"), thickness=cv2.FILLED)
    cv2.circle(image, (160, 120), 6, TABLE_RGB, thickness=cv2.FILLED)  # a hole (a highlight, say)
    image[10, 10] = image[200, 300] = (0, 0, 0)  # single-pixel noise
    (blob,) = blobs_of(image)
    filled = np.zeros((H, W), np.uint8)
    cv2.circle(filled, (160, 120), 30, 1, thickness=cv2.FILLED)
    # The opening that removes the specks also takes the disc's four one-pixel tips.
    expected = cv2.morphologyEx(filled, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
    assert int(filled.sum()) - int(expected.sum()) == 4
    assert blob.area_px == int(expected.sum())


def test_touching_objects_of_two_colours_are_split_along_the_colour_edge():
    image = background()
    cv2.rectangle(image, (40, 60), (99, 119), colour("red"), thickness=cv2.FILLED)
    cv2.rectangle(image, (100, 80), (149, 139), colour("yellow"), thickness=cv2.FILLED)
    blobs = blobs_of(image)
    assert len(blobs) == 2
    areas = sorted(b.area_px for b in blobs)
    assert areas == pytest.approx(sorted([60 * 60, 50 * 60]), rel=0.03)
    assert all(b.split and not b.merged for b in blobs)


def test_touching_discs_of_one_colour_are_cut_at_the_neck():
    image = background()
    cv2.circle(image, (110, 120), 30, colour("orange"), thickness=cv2.FILLED)
    cv2.circle(image, (168, 120), 30, colour("orange"), thickness=cv2.FILLED)
    blobs = blobs_of(image)
    assert len(blobs) == 2
    for blob in blobs:
        assert blob.area_px == pytest.approx(np.pi * 30.5**2, rel=0.05)
        assert not blob.merged
    centres = sorted(b.x0 + b.mask.shape[1] / 2 for b in blobs)
    assert centres == pytest.approx([110, 168], abs=2.0)


def test_a_blob_with_a_lone_notch_is_flagged_merged_with_the_reason():
    # Two boxes of one colour in an L: a single concave corner, nothing to cut between.
    image = background()
    cv2.rectangle(image, (60, 60), (159, 99), colour("purple"), thickness=cv2.FILLED)
    cv2.rectangle(image, (60, 100), (99, 179), colour("purple"), thickness=cv2.FILLED)
    (blob,) = blobs_of(image)
    assert blob.merged
    assert blob.notches == 1
    assert "do not pair into a cut" in blob.reason


def test_the_marker_is_found_only_in_its_hue_range_and_roi():
    image = background()
    cv2.rectangle(image, (200, 30), (249, 49), tuple(int(v) for v in rgb_of_hue(MARKER_HUE, 230, 235)), cv2.FILLED)
    cv2.rectangle(image, (20, 150), (69, 169), colour("purple"), cv2.FILLED)  # purple is not magenta
    hsv = cv2.cvtColor(image, cv2.COLOR_RGB2HSV)
    marker = find_marker(hsv)
    assert marker is not None and marker.area_px == 50 * 20
    assert (marker.cols.min(), marker.rows.min(), marker.cols.max(), marker.rows.max()) == (200, 30, 249, 49)
    assert not marker.touches_border
    assert find_marker(hsv, roi=(0, 100, 150, 140)) is None
    assert find_marker(hsv, roi=(190, 20, 80, 40)).area_px == 1000


def test_parameters_are_checked_with_the_value_quoted():
    with pytest.raises(ValueError, match="open_px=4 must be an odd number"):
        SegmentationParams(open_px=4)
    with pytest.raises(ValueError, match=r"marker_hue=\(170, 160\)"):
        SegmentationParams(marker_hue=(170, 160))
