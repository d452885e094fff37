"""Grasps from a perceived object, best first (`executor.motion.grasping.grasp_candidates`)."""

import math

import numpy as np
import pytest

from executor.motion.grasping import FINGER_DEPTH, GraspParams, ObjectEstimate, grasp_candidates


def _estimate(length: float, width: float, yaw: float = 0.3) -> ObjectEstimate:
    return ObjectEstimate(belief_id="b0", p_W=(0.4, -0.2), yaw=yaw, length=length + 0.003, width=width + 0.003,
                          grip_width=width, grip_length=length, height=0.02, support="table", support_z=0.75)


def _offset(grasp, estimate: ObjectEstimate) -> float:
    """How far G lies from the footprint's centre along the object's major axis (m)."""
    axis = np.array([math.cos(estimate.yaw), math.sin(estimate.yaw)])
    return float((grasp.X_WG.translation()[:2] - np.asarray(estimate.p_W)) @ axis)


def test_a_tea_bag_is_grasped_centred_then_off_centre_then_across_its_length():
    params = GraspParams()
    bag = _estimate(0.075, 0.065)
    grasps = grasp_candidates(bag, params)
    # Centred across the width, wide then narrow.
    assert [_offset(g, bag) for g in grasps[:2]] == pytest.approx([0.0, 0.0], abs=1e-9)
    assert [g.opening for g in grasps[:2]] == pytest.approx([0.065 + 0.03, 0.065 + 0.01])
    # Then 0.0375 - 0.011 - 0.008 = 1.85 cm either way along its length (the pads, 2.2 cm
    # deep, 8 mm inside its ends), so that the palm keeps clear of a fixture beside one end.
    offsets = [_offset(g, bag) for g in grasps[2:6]]
    assert sorted(offsets) == pytest.approx([-0.0185, -0.0185, 0.0185, 0.0185])
    assert max(abs(o) for o in offsets) + 0.5 * FINGER_DEPTH <= 0.5 * 0.075 - params.pad_inset + 1e-9
    # Last, across its length: 7.5 cm and the clearances fit the 10 cm opening.
    assert all(g.yaw == pytest.approx(bag.yaw) for g in grasps[:6])
    assert grasps[-1].yaw == pytest.approx(bag.yaw + math.pi / 2) and grasps[-1].across == pytest.approx(0.075)


def test_a_long_object_is_grasped_at_most_max_offset_from_its_centre():
    marker = _estimate(0.135, 0.015)
    offsets = {round(_offset(g, marker), 6) for g in grasp_candidates(marker)}
    assert offsets == {0.0, -0.035, 0.035}


def test_an_object_too_short_to_grasp_off_centre_is_grasped_centred_only():
    # A 4.5 cm bottle: the pads would leave its ends 1 cm off centre.
    bottle = _estimate(0.045, 0.045)
    assert {round(_offset(g, bottle), 6) for g in grasp_candidates(bottle)} == {0.0}
