"""Bad inputs give a clear error or an empty world state with the reason, never a crash
deep inside OpenCV."""

import math
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from perception.percepts import PerceptSet, PerceptSpec
from perception.pipeline import EmptyTable, PerceptionInputError, Perceiver
from tests.perception.raycast_scenes import SHELF, Shelf, calibration_of, overhead_camera, render

H, W = 240, 320


@pytest.fixture(scope="module")
def calibration():
    return calibration_of(overhead_camera(W, H, fov_y=math.radians(40.0), centre=(0.34, 0.0)), shelf=SHELF)


@pytest.fixture(scope="module")
def perceiver(calibration):
    return Perceiver(calibration)


@pytest.fixture(scope="module")
def empty_scene(calibration):
    """A frame of the shelf on the table, nothing else (colour, depth)."""
    return render(overhead_camera(W, H, fov_y=math.radians(40.0), centre=(0.34, 0.0)), (), Shelf(0.34, 0.0))


def test_a_frame_of_the_fixtures_is_no_longer_an_argument(calibration, empty_scene):
    # The pipeline takes no frame of the scene's fixtures: a real robot has none.
    with pytest.raises(TypeError):
        Perceiver(calibration, empty_scene[0])


def test_empty_table_frames_of_the_wrong_kind_are_refused(calibration):
    with pytest.raises(PerceptionInputError, match=r"EmptyTable\(rgb, depth\), got ndarray"):
        Perceiver(calibration, empty_table=np.ones((H, W, 3), np.uint8))
    with pytest.raises(PerceptionInputError, match="empty_table.rgb is all black"):
        Perceiver(calibration, empty_table=EmptyTable(np.zeros((H, W, 3), np.uint8)))
    with pytest.raises(PerceptionInputError, match="empty_table.depth is 321x240 px"):
        Perceiver(calibration, empty_table=EmptyTable(np.ones((H, W, 3), np.uint8), np.ones((H, W + 1), np.float32)))


@pytest.mark.parametrize(
    "image, message",
    [
        (np.zeros((H, W), np.uint8), r"shape \(240, 320\); expected a colour image of shape \(240, 320, 3\)"),
        (np.zeros((H, W, 4), np.uint8), r"4 channels \(RGBA.*pass rgb\[\.\.\., :3\]"),
        (np.zeros((H, W, 3), np.float32), r"dtype float32; expected uint8.*\* 255"),
        (np.zeros((H, W, 3), np.uint16), "dtype uint16; expected uint8"),
        (np.zeros((480, 640, 3), np.uint8), "640x480 px but the calibration is for 320x240"),
        (np.zeros((0, 0, 3), np.uint8), "empty"),
        ([[0, 0, 0]], "must be a numpy array of shape"),
        (None, "got NoneType"),
    ],
)
def test_a_frame_of_the_wrong_shape_or_type(perceiver, image, message):
    with pytest.raises(PerceptionInputError, match=message):
        perceiver.perceive(image)


@pytest.mark.parametrize(
    "depth, message",
    [
        (np.zeros((H, W), np.uint16), "16-bit depth is usually millimetres: pass depth_mm / 1000.0"),
        (np.zeros((H, W, 1), np.float32), r"pass depth\[\.\.\., 0\]"),
        (np.zeros((H, W + 1), np.float32), "321x240 px"),
        (np.zeros((H, W, 3), np.float32), "expected \\(240, 320\\)"),
    ],
)
def test_a_depth_image_of_the_wrong_shape_or_type(perceiver, empty_scene, depth, message):
    with pytest.raises(PerceptionInputError, match=message):
        perceiver.perceive(empty_scene[0], depth)


def test_an_all_black_frame_gives_an_empty_state_with_the_reason(perceiver):
    state = perceiver.perceive(np.zeros((H, W, 3), np.uint8), time=4.0)
    assert len(state) == 0 and state.time == 4.0
    assert state.issues == ("the frame is all black (no light or no render): nothing perceived",)


def test_the_fixtures_alone_give_no_beliefs(perceiver, empty_scene):
    for depth in (empty_scene[1], None):
        state = perceiver.perceive(*((empty_scene[0],) if depth is None else empty_scene))
        assert len(state) == 0 and state.issues == ()
        assert state.landmarks["shelf"] == pytest.approx((0.34, 0.0, 0.0), abs=0.001)


def test_a_depth_image_without_valid_pixels_falls_back_to_colour(perceiver, empty_scene):
    state = perceiver.perceive(empty_scene[0], np.full((H, W), np.nan, np.float32))
    assert len(state) == 0
    assert state.issues == ("the depth image has no valid pixel: perceived from colour alone",)


def test_percepts_perception_cannot_compute_are_refused(calibration):
    percepts = PerceptSet([PerceptSpec("weight", 1, 0.1)])
    with pytest.raises(PerceptionInputError, match=r"cannot compute percepts \['weight'\]"):
        Perceiver(calibration, percepts=percepts)


def test_a_wrong_calibration_type_is_refused():
    with pytest.raises(PerceptionInputError, match="Calibration.from_camera"):
        Perceiver({"H": 1})


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    shape=st.sampled_from([(H, W, 3), (H, W), (H, W, 4), (H, W, 1), (1, W, 3), (H, 1, 3), (3,), (H, W, 3, 1)]),
    dtype=st.sampled_from([np.uint8, np.uint16, np.int32, np.float32, np.float64, np.bool_]),
    fill=st.sampled_from(["zeros", "max", "noise"]),
    with_depth=st.booleans(),
)
def test_any_array_is_either_perceived_or_refused_clearly(perceiver, shape, dtype, fill, with_depth):
    rng = np.random.default_rng(0)
    if fill == "zeros":
        image = np.zeros(shape, dtype)
    elif fill == "max":
        image = np.ones(shape, dtype) * (255 if dtype == np.uint8 else 1)
    else:
        image = (rng.random(shape) * 255).astype(dtype)
    depth = rng.uniform(0.5, 1.2, (H, W)).astype(np.float32) if with_depth else None
    try:
        state = perceiver.perceive(image, depth)
    except PerceptionInputError as err:
        assert str(err)
    else:
        assert image.shape == (H, W, 3) and image.dtype == np.uint8
        assert all(np.isfinite(v).all() for b in state for v in b.values.values())


def test_the_image_pipeline_imports_neither_drake_nor_the_higher_layers():
    code = (
        "import perception.pipeline, perception.calibration, perception.segmentation, perception.features, sys; "
        "print(' '.join(sorted(sys.modules)))"
    )
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True).stdout.split()
    assert "cv2" in out
    assert not [m for m in out if m.split(".")[0] in {"pydrake", "executor", "learning"}]
    plain = subprocess.run(
        [sys.executable, "-c", "import perception, perception.state, sys; print('cv2' in sys.modules)"],
        check=True,
        capture_output=True,
        text=True,
    ).stdout.strip()
    assert plain == "False"
