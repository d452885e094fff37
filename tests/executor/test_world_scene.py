"""The built world: structure, resting objects, and the camera model against the renders."""

import dataclasses
import math

import numpy as np
import pytest

from executor.world.diagram import build_world
from executor.world.layout import Layout, sample_layout
from executor.world.scenario import load_scenario
from executor.world.tasks import ShelfPose, shelf_polygon


@pytest.fixture(scope="module")
def scenario():
    return load_scenario()


@pytest.fixture(scope="module")
def world(scenario):
    # 5 ms: fast, and the resting check below holds at this step too.
    return build_world(scenario, time_step=0.005)


def test_world_structure(world, scenario):
    plant = world.plant
    assert plant.time_step() == 0.005
    assert world.command_names[:9] == world.arm_joint_names("left") + world.finger_joint_names("left")
    assert len(world.command_names) == 18 and plant.num_actuators() == 18
    assert set(world.object_names) == {o.name for o in scenario.objects}
    for arm in world.arms:
        assert world.gripper_frame(arm).name() == f"{arm}_tool"
        assert len(world.position_indices(arm)) == 7
    config = plant.get_contact_model()
    assert str(config).endswith("kHydroelasticWithFallback")
    assert plant.get_discrete_contact_approximation().name == "kLagged"
    assert world.diagram.HasSubsystemNamed("overhead_camera")
    assert world.diagram.HasSubsystemNamed("command_source")
    # The finger joints open 0 to 5 cm each (a 0 to 10 cm opening), effort-limited to 40 N.
    for name in world.finger_joint_names("left"):
        joint = plant.GetJointByName(name)
        assert joint.position_lower_limits()[0] == 0.0 and joint.position_upper_limits()[0] == pytest.approx(0.05)
        assert plant.GetJointActuatorByName(name).effort_limit() == pytest.approx(40.0)


@pytest.mark.parametrize("seed", [0, 1])
def test_objects_at_rest_move_less_than_5_mm_in_1_s(world, scenario, seed):
    layout = sample_layout(scenario, np.random.default_rng(seed), task="T5")
    assert "shelf" in layout.supports.values() and "table" in layout.supports.values()
    context = world.create_context()
    world.apply_layout(context, layout)
    before = {n: X.translation().copy() for n, X in world.object_poses(context).items()}
    shelf_before = world.shelf_pose(context)
    simulator = world.make_simulator(context)
    simulator.AdvanceTo(1.0)
    after = world.object_poses(context)
    moved = {n: float(np.linalg.norm(after[n].translation() - before[n])) for n in before}
    print(f"seed {seed}: largest displacement {max(moved.values()) * 1000:.2f} mm ({max(moved, key=moved.get)})")
    assert set(moved) == set(layout.poses)
    assert max(moved.values()) < 0.005, moved
    assert world.shelf_pose(context) == shelf_before
    result = world.settle(simulator, max_time=0.5)
    assert result.settled and result.max_speed < 2e-3


def test_camera_model_matches_the_scenario(world, scenario):
    camera = world.camera_model()
    assert (camera.width, camera.height) == (scenario.camera.width, scenario.camera.height)
    fy = scenario.camera.height / (2 * math.tan(math.radians(scenario.camera.focal.y) / 2))
    assert camera.K[1, 1] == pytest.approx(fy)
    # Looking straight down: image right is the robot's right (-y), image up is +x.
    R = camera.X_WC[:3, :3]
    np.testing.assert_allclose(R[:, 0], [0, -1, 0], atol=1e-12)
    np.testing.assert_allclose(R[:, 1], [-1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(R[:, 2], [0, 0, -1], atol=1e-12)
    # The whole table top is in view.
    (cx, cy), (sx, sy) = scenario.table.center_xy, scenario.table.size
    corners = [[cx + a * sx / 2, cy + b * sy / 2, scenario.table.top_z] for a in (-1, 1) for b in (-1, 1)]
    uv = camera.project(np.array(corners))
    assert np.all(uv >= 0) and np.all(uv[:, 0] < camera.width) and np.all(uv[:, 1] < camera.height)


@pytest.mark.parametrize("seed", [2, 3])
def test_each_object_appears_where_the_camera_model_projects_it(world, scenario, seed):
    layout = sample_layout(scenario, np.random.default_rng(seed))
    context = world.create_context()
    world.apply_layout(context, layout)
    rgb, depth = world.render(context)
    labels = world.render_labels(context)
    camera = world.camera_model()
    assert rgb.shape == (480, 640, 3) and rgb.dtype == np.uint8
    assert depth.shape == (480, 640) and depth.dtype == np.float32
    errors, centre_errors = {}, {}
    for name, X_WO in world.object_poses(context).items():
        kind = scenario.kinds[scenario.object(name).kind]
        mask = labels == world.object_label(name)
        # The top face: the object's pixels whose depth is that of its top (the sides seen in
        # perspective are left out).
        p_top = X_WO.translation() + X_WO.rotation().matrix() @ [0, 0, 0.5 * kind.size[2]]
        top = mask & (np.abs(depth - camera.depth_of(p_top)) < 0.004)
        v, u = np.nonzero(top)
        assert len(u) > 50, f"{name} is hardly visible ({len(u)} px)"
        errors[name] = float(np.linalg.norm(np.array([u.mean(), v.mean()]) - camera.project(p_top)))
        # The whole silhouette's centroid against the projection of the object's origin.
        v_all, u_all = np.nonzero(mask)
        centre_errors[name] = float(np.linalg.norm([u_all.mean(), v_all.mean()] - camera.project(X_WO.translation())))
        # And the depth image holds the camera-frame z there.
        assert np.median(depth[top]) == pytest.approx(camera.depth_of(p_top), abs=0.003)
    print(f"pixel errors (px): top face max {max(errors.values()):.2f}, silhouette max {max(centre_errors.values()):.2f}")
    assert max(errors.values()) < 3.0, errors
    assert max(centre_errors.values()) < 3.0, centre_errors


def test_colours_render_with_their_hue(world, scenario):
    import cv2

    layout = sample_layout(scenario, np.random.default_rng(4))
    context = world.create_context()
    world.apply_layout(context, layout)
    rgb, depth = world.render(context)
    labels = world.render_labels(context)
    hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)
    for name, X_WO in world.object_poses(context).items():
        spec = scenario.object(name)
        r, g, b = scenario.colours[spec.colour]
        expected = cv2.cvtColor(np.uint8([[[round(255 * r), round(255 * g), round(255 * b)]]]), cv2.COLOR_RGB2HSV)[0, 0]
        mask = labels == world.object_label(name)
        hue = np.median(hsv[..., 0][mask & (hsv[..., 2] > 100)])
        # Same bin of a 16-bin histogram over [0, 180).
        assert int(hue // 11.25) == int(expected[0] // 11.25), (name, hue, expected)
    # The table and shelf are low-saturation.
    table = labels == int(world.plant.GetBodyByName("table_top").index())
    assert np.median(hsv[..., 1][table]) < 60


def test_the_fixtures_render_at_their_known_dimensions(world, scenario):
    # Perception knows the fixtures only by the scenario's numbers (docs/design.md §3): the shelf
    # top is seen at its height where the layout puts the shelf, the table at its plane.
    shelf = sample_layout(scenario, np.random.default_rng(5)).shelf
    layout = Layout(shelf, {}, {})
    context = world.create_context()
    world.apply_layout(context, layout)
    _, depth = world.render(context)
    camera = world.camera_model()
    centre = shelf_polygon(scenario, layout.shelf).mean(0)
    u, v = np.round(camera.project(np.r_[centre, scenario.shelf_z()])).astype(int)
    assert depth[v, u] == pytest.approx(camera.depth_of(np.r_[centre, scenario.shelf_z()]), abs=1e-4)
    # Moved 2 cm along its width, the shelf's top is seen 2 cm further that way.
    moved_centre = shelf.to_world([0.0, 0.02])
    moved = ShelfPose(float(moved_centre[0]), float(moved_centre[1]), shelf.yaw)
    world.apply_layout(context, dataclasses.replace(layout, shelf=moved))
    edge = shelf.to_world([0.0, 0.5 * scenario.shelf.size[1] + 0.01])
    u, v = np.round(camera.project(np.r_[edge, scenario.shelf_z()])).astype(int)
    assert world.render(context)[1][v, u] == pytest.approx(camera.depth_of(np.r_[edge, scenario.shelf_z()]), abs=1e-4)
    table_point = np.r_[scenario.table.center_xy[0], scenario.table.center_xy[1] - 0.4, scenario.table.top_z]
    u, v = np.round(camera.project(table_point)).astype(int)
    assert depth[v, u] == pytest.approx(camera.depth_of(table_point), abs=1e-4)
