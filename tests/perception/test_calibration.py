"""The table homography, height correction and the calibration's JSON round trip."""

import json
import math

import numpy as np
import pytest

from perception.calibration import Calibration, ShelfSpec, shelf_to_world, world_to_shelf
from perception.files import DataFormatError
from tests.perception.raycast_scenes import TABLE_Z, overhead_camera


@pytest.fixture(scope="module")
def camera():
    return overhead_camera(fov_y=math.radians(40.0), centre=(0.34, 0.0))


@pytest.fixture(scope="module")
def calibration(camera):
    return Calibration.from_camera(camera, TABLE_Z, shelf=ShelfSpec())


def test_homography_maps_pixels_to_the_table_points_they_see(camera, calibration):
    rng = np.random.default_rng(0)
    p_W = np.column_stack([rng.uniform(0.1, 0.6, 50), rng.uniform(-0.45, 0.45, 50), np.full(50, TABLE_Z)])
    uv = camera.project(p_W)
    np.testing.assert_allclose(calibration.table_point(uv), p_W[:, :2], atol=1e-7)
    np.testing.assert_allclose(calibration.world_to_pixel(p_W), uv, atol=1e-5)
    assert calibration.reprojection_rms_m < 1e-7
    assert calibration.camera_height == pytest.approx(1.0)
    # 40 degrees over 480 rows at 1 m: 2 tan(20 deg) / 480 = 1.5165 mm per pixel.
    assert calibration.pixel_size() == pytest.approx(2 * math.tan(math.radians(20.0)) / 480, rel=1e-6)
    assert calibration.pixel_size(0.12) == pytest.approx(0.88 * calibration.pixel_size(), rel=1e-9)


def test_points_above_the_table_are_corrected_for_their_height(camera, calibration):
    # A point 12 cm up (the shelf top), 0.3 m from the nadir: the homography alone puts
    # it 0.3 * 0.12 / 0.88 = 4.1 cm too far out; the correction puts it back.
    p_W = np.array([0.34 + 0.3, 0.05, TABLE_Z + 0.12])
    uv = camera.project(p_W)
    p_H = calibration.table_point(uv)
    assert np.hypot(*(p_H - p_W[:2])) == pytest.approx(np.hypot(0.3, 0.05) * 0.12 / 0.88, rel=1e-6)
    np.testing.assert_allclose(calibration.correct_for_height(p_H, 0.12), p_W[:2], atol=1e-7)
    np.testing.assert_allclose(calibration.pixel_to_world(uv, height=0.12), p_W, atol=1e-7)
    np.testing.assert_allclose(calibration.world_to_pixel(p_W), uv, atol=1e-5)


def test_height_from_depth_and_the_table_depth_image(camera, calibration):
    p_W = np.array([[0.2, -0.3, TABLE_Z + 0.075], [0.5, 0.4, TABLE_Z], [0.34, 0.0, TABLE_Z + 0.14]])
    uv = camera.project(p_W)
    np.testing.assert_allclose(calibration.height_from_depth(uv, camera.depth_of(p_W)), [0.075, 0.0, 0.14], atol=1e-9)
    image = calibration.table_depth_image()
    assert image.shape == (480, 640)
    assert image[240, 320] == pytest.approx(1.0, abs=1e-6)


def test_json_round_trip_keeps_every_number(calibration, tmp_path):
    path = calibration.save(tmp_path / "calibration.json")
    loaded = Calibration.load(path)
    np.testing.assert_array_equal(loaded.H_WI, calibration.H_WI)
    np.testing.assert_array_equal(loaded.p_WC, calibration.p_WC)
    np.testing.assert_array_equal(loaded.inverse_depth_plane, calibration.inverse_depth_plane)
    assert loaded.image_size == (640, 480)
    assert loaded.table_z == calibration.table_z
    assert loaded.shelf == calibration.shelf
    assert Calibration.from_json(json.loads(json.dumps(calibration.to_json()))).to_json() == calibration.to_json()


def test_bad_calibration_files_name_the_field(calibration, tmp_path):
    data = calibration.to_json()
    del data["p_WC"]
    with pytest.raises(DataFormatError, match=r"calibration\.p_WC: missing field"):
        Calibration.from_json(data)
    data = calibration.to_json()
    data["H_WI"][1] = [1.0, "x", 0.0]
    with pytest.raises(DataFormatError, match=r"H_WI\[1\]"):
        Calibration.from_json(data)
    data = calibration.to_json()
    data["format"] = "something-else"
    with pytest.raises(DataFormatError, match="grounded-goals.calibration"):
        Calibration.from_json(data)
    data = calibration.to_json()
    data["shelf"]["top_height"] = -1.0
    with pytest.raises(DataFormatError, match="top_height"):
        Calibration.from_json(data)
    with pytest.raises(DataFormatError, match="no such calibration file"):
        Calibration.load(tmp_path / "missing.json")


def test_too_few_or_collinear_correspondences_are_refused():
    uv = np.array([[0, 0], [10, 0], [0, 10]], float)
    with pytest.raises(ValueError, match="at least 4 correspondences, got 3"):
        Calibration.from_correspondences(
            uv, uv / 100, table_z=0.75, p_WC=[0, 0, 1.75], depths=np.ones(3), image_size=(640, 480)
        )
    line = np.column_stack([np.arange(6.0), np.arange(6.0)])
    with pytest.raises(ValueError, match="collinear|singular"):
        Calibration.from_correspondences(
            line, line / 100, table_z=0.75, p_WC=[0, 0, 1.75], depths=np.ones(6), image_size=(640, 480)
        )


def test_a_camera_below_the_table_is_refused(calibration):
    with pytest.raises(ValueError, match="above the table plane"):
        Calibration(
            image_size=(640, 480),
            H_WI=calibration.H_WI,
            table_z=0.75,
            p_WC=[0.34, 0.0, 0.5],
            inverse_depth_plane=calibration.inverse_depth_plane,
        )


@pytest.mark.parametrize("yaw_deg", [-20.0, -7.5, 0.0, 13.0, 20.0])
def test_shelf_pose_from_its_marker_either_way_round(yaw_deg):
    spec = ShelfSpec(marker_offset=(0.065, 0.0), marker_yaw=math.pi / 2)
    yaw = math.radians(yaw_deg)
    pose = (0.33, -0.02, yaw)
    p_WM = shelf_to_world(pose, spec.marker_offset)
    for axis in (yaw + math.pi / 2, yaw - math.pi / 2):
        x, y, found_yaw = spec.shelf_pose_from_marker(p_WM, axis)
        assert (x, y) == pytest.approx(pose[:2], abs=1e-12)
        assert found_yaw == pytest.approx(yaw, abs=1e-12)
    np.testing.assert_allclose(world_to_shelf(pose, p_WM), spec.marker_offset, atol=1e-12)


def test_shelf_spec_validation_quotes_the_value():
    with pytest.raises(ValueError, match=r"size=\(0\.2, -0\.3\)"):
        ShelfSpec(size=(0.2, -0.3))
    with pytest.raises(ValueError, match="top_height=nan"):
        ShelfSpec(top_height=float("nan"))
