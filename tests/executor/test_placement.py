"""Placement sampling: prototype first, outward by activation, rejections counted."""

import math

import numpy as np
import pytest

from executor.motion.placement import (
    Fitting,
    PlacementCandidate,
    choose_placement,
    leave_room_first,
    placement_candidates,
    satisfies_placement,
)
from executor.motion.planning import PlanningError
from executor.world.footprints import Footprint, Support, from_frame, to_frame
from learning.goal import EXPECTATION, GoalTerm
from learning.model import PerceptModel

RNG = np.random.default_rng(0)
RIGHT = GoalTerm("location", EXPECTATION, PerceptModel(sigma_floor=1e-3).fit(RNG.uniform([0.25, -0.4], [0.5, -0.1], (200, 2))))
SHELF_TOP = GoalTerm("shelf_location", EXPECTATION, PerceptModel(sigma_floor=1e-3).fit(RNG.uniform([-0.06, -0.1], [0.04, 0.1], (200, 2))))
TABLE = Support("table", Footprint(0.36, 0.0, 0.40, 0.90), 0.75)
SHELF_POSE = (0.40, 0.05, 0.3)
SHELF = Support("shelf", Footprint(*SHELF_POSE[:2], 0.20, 0.30, SHELF_POSE[2]), 0.87)


def test_frames_round_trip():
    p = np.array([[0.5, -0.2], [0.1, 0.3]])
    assert from_frame(SHELF_POSE, to_frame(SHELF_POSE, p)) == pytest.approx(p)
    assert to_frame((1.0, 0.0, math.pi / 2), [[1.0, 1.0]]) == pytest.approx(np.array([[1.0, 0.0]]))


def test_candidates_start_at_the_prototype_and_fall_in_activation():
    cands = placement_candidates([RIGHT], None, rng=np.random.default_rng(1))
    assert cands[0].p_W == pytest.approx(RIGHT.model.mean_) and cands[0].activation == pytest.approx(1.0)
    a = [c.activation for c in cands]
    assert all(x >= y for x, y in zip(a, a[1:]))
    assert all(RIGHT.model.membership(c.p_W) == 1 for c in cands)
    assert len(cands) > 250  # most of the box samples are inside the model


def test_shelf_frame_expectations_are_placed_through_the_shelf_pose():
    cands = placement_candidates([SHELF_TOP], SHELF_POSE, rng=np.random.default_rng(1))
    assert cands[0].p_W == pytest.approx(from_frame(SHELF_POSE, SHELF_TOP.model.mean_[None])[0])
    assert all(SHELF.top.contains_points(c.p_W[None])[0] for c in cands[:50])
    with pytest.raises(PlanningError, match="shelf was not seen"):
        placement_candidates([SHELF_TOP], None, rng=np.random.default_rng(1))


def test_where_a_placement_satisfies_every_location_term_of_he():
    mean = RIGHT.model.mean_
    shelf_mean = from_frame(SHELF_POSE, SHELF_TOP.model.mean_[None])[0]
    far = [0.9, 0.9]
    assert satisfies_placement([RIGHT], [mean, far], None).tolist() == [True, False]
    # Every term must hold, a shelf-frame term needs the shelf's pose, and without a location
    # term no point counts.
    assert SHELF_TOP.model.membership(to_frame(SHELF_POSE, mean[None])[0]) == 0  # off the shelf
    assert satisfies_placement([RIGHT, SHELF_TOP], [mean], SHELF_POSE).tolist() == [False]
    assert satisfies_placement([SHELF_TOP], [shelf_mean], SHELF_POSE).tolist() == [True]
    assert satisfies_placement([SHELF_TOP], [shelf_mean], None).tolist() == [False]
    assert satisfies_placement([], [mean], None).tolist() == [False]
    # Just inside the edge of the 2.5 sigma box (margin 1) in; a little beyond, out.
    beyond = mean + 1.01 * RIGHT.model.tau_[0] * RIGHT.model.components_[0]
    inside = mean + 0.999 * RIGHT.model.tau_[0] * RIGHT.model.components_[0]
    assert satisfies_placement([RIGHT], [inside, beyond], None).tolist() == [True, False]


def test_anywhere_in_the_other_frame_neither_bounds_nor_ranks_a_placement():
    # The place modelled in the table's frame, "anywhere near the shelf" in the shelf's (the
    # learner's frame groups): the candidates are the location term's alone, as if the
    # other term were not there, and "anywhere" alone is no place to put anything.
    anywhere = GoalTerm("shelf_location", EXPECTATION,
                        PerceptModel(sigma_floor=1e-3).fit(RNG.uniform([-0.8, -0.8], [0.8, 0.8], (200, 2))),
                        "any:shelf_location", "anywhere near the shelf")
    assert anywhere.is_general and not RIGHT.is_general
    alone = placement_candidates([RIGHT], SHELF_POSE, rng=np.random.default_rng(1))
    both = placement_candidates([RIGHT, anywhere], SHELF_POSE, rng=np.random.default_rng(1))
    assert [tuple(c.p_W) for c in both] == [tuple(c.p_W) for c in alone]
    far = np.array([[0.40, 0.30]])  # on the table's left, inside "anywhere"
    assert not satisfies_placement([RIGHT, anywhere], far, SHELF_POSE)[0]
    with pytest.raises(PlanningError, match="expects no location"):
        placement_candidates([anywhere], SHELF_POSE, rng=np.random.default_rng(1))


def test_choose_rejects_collisions_overhangs_and_unreachable_poses_in_order():
    bag = Footprint(0.0, 0.0, 0.075, 0.065, 0.2)
    proto = RIGHT.model.mean_
    blocker = bag.moved(*proto)
    cands = placement_candidates([RIGHT], None, rng=np.random.default_rng(2))
    unreachable = {"n": 0}

    def reach(fp, support):
        unreachable["n"] += 1
        return unreachable["n"] > 3  # the first three free spots cannot be reached

    chosen = choose_placement(cands, bag, [SHELF, TABLE], [blocker], reachable=reach)
    assert chosen.support.name == "table"
    assert chosen.rejected["collides"] >= 1 and chosen.rejected["unreachable"] == 3
    assert not chosen.footprint.overlaps(blocker, clearance=0.015)
    assert chosen.footprint.inside(TABLE.top, margin=0.01)


def test_no_free_placement_names_the_reasons():
    bag = Footprint(0.0, 0.0, 0.075, 0.065)
    cands = [PlacementCandidate(np.array([0.36, -0.45]), 0.9, 0.1), PlacementCandidate(np.array([0.3, -0.2]), 0.5, 0.5)]
    wall = Footprint(0.3, -0.2, 0.2, 0.2)
    with pytest.raises(PlanningError, match=r"place: no free placement .*2 candidates: 1 collides, 1 overhangs"):
        choose_placement(cands, bag, [TABLE], [wall])


def test_footprint_geometry():
    a = Footprint(0.0, 0.0, 0.2, 0.1)
    assert a.overlaps(Footprint(0.15, 0.0, 0.2, 0.1))
    assert not a.overlaps(Footprint(0.25, 0.0, 0.2, 0.1))
    assert a.overlaps(Footprint(0.21, 0.0, 0.2, 0.1), clearance=0.02)
    assert not a.overlaps(Footprint(0.15, 0.15, 0.1, 0.1, math.pi / 4))
    assert Footprint(0.0, 0.0, 0.05, 0.05, 0.7).inside(a)
    assert not Footprint(0.09, 0.0, 0.05, 0.05).inside(a)


def test_the_batched_geometry_agrees_with_the_footprint_tests():
    # where_it_fits tests every candidate at every turn against every obstacle at once; it
    # must say what Footprint.inside and Footprint.overlaps say of each one.
    from executor.world.footprints import _inside, _overlaps_any

    rng = np.random.default_rng(1)
    for _ in range(200):
        fp = Footprint(0, 0, rng.uniform(0.02, 0.15), rng.uniform(0.02, 0.1), rng.uniform(-3, 3))
        top = Footprint(*rng.uniform(-0.1, 0.1, 2), *rng.uniform(0.2, 0.5, 2), rng.uniform(-3, 3))
        others = [Footprint(*rng.uniform(-0.2, 0.2, 2), *rng.uniform(0.02, 0.15, 2), rng.uniform(-3, 3))
                  for _ in range(int(rng.integers(1, 4)))]
        P = rng.uniform(-0.25, 0.25, size=(10, 2))
        yaws = fp.yaw + rng.uniform(-3, 3, size=4)
        half = np.array([fp.length / 2, fp.width / 2])
        inside, overlaps = _inside(P, yaws, half, top, 0.01), _overlaps_any(P, yaws, half, others, 0.006)
        for i in range(len(P)):
            for j in range(len(yaws)):
                placed = fp.moved(P[i, 0], P[i, 1], yaws[j])
                assert inside[i, j] == placed.inside(top, margin=0.01)
                assert overlaps[i, j] == any(placed.overlaps(o, clearance=0.006) for o in others)
        # A centre per point and turn (the fingers turning with the object around it).
        C = P[:, None, :] + rng.uniform(-0.05, 0.05, size=(len(P), len(yaws), 2))
        moving = _overlaps_any(C, yaws, half, others, 0.006)
        for i in range(len(P)):
            for j in range(len(yaws)):
                placed = fp.moved(C[i, j, 0], C[i, j, 1], yaws[j])
                assert moving[i, j] == any(placed.overlaps(o, clearance=0.006) for o in others)


def test_corners_within_the_clearance_overlap():
    # Two squares corner to corner, 4 mm apart along the diagonal: closer than 6 mm.
    a = Footprint(0.0, 0.0, 0.1, 0.1, math.pi / 4)
    b = Footprint(0.1 * math.sqrt(2) + 0.004, 0.0, 0.1, 0.1, math.pi / 4)
    assert a.overlaps(b, clearance=0.006) and not a.overlaps(b, clearance=0.002)


# A support around the origin, for the hand-made geometry below.
FLOOR = Support("table", Footprint(0.0, 0.0, 1.0, 1.0), 0.75)


def _line(xs, y=0.0):
    return [PlacementCandidate(np.array([x, y]), 1.0 - 0.01 * k, 0.0) for k, x in enumerate(xs)]


def test_the_fingers_need_room_beside_the_object_only_across_the_grasp():
    # A tea bag 7.5 x 6.5 cm, grasped across its width: the fingers, 2.2 cm deep, stick out
    # 2.6 cm on either side along y. A neighbour 1.5 cm away along x leaves them room; one
    # 1.5 cm away along y does not.
    bag = Footprint(0.0, 0.0, 0.075, 0.065, 0.0)
    hand = (0.0, 0.0, 0.022, 0.065 + 0.01 + 0.032, 0.0)
    beside_x = Footprint(0.075 + 0.015, 0.0, 0.075, 0.065)
    beside_y = Footprint(0.0, 0.065 + 0.015, 0.075, 0.065)
    spot = _line([0.0])
    geometry = {"clearance": 0.004, "hand_clearance": 0.007}
    assert choose_placement(spot, bag, [FLOOR], [beside_x], hand=hand, **geometry).footprint.x == 0.0
    with pytest.raises(PlanningError, match="1 collides"):
        choose_placement(spot, bag, [FLOOR], [beside_y], hand=hand, **geometry)
    # A flat fixture there (the shelf's marker) is no obstacle to the fingers, which pass above.
    assert choose_placement(spot, bag, [FLOOR], [beside_y], hand=hand, hand_obstacles=[], **geometry).footprint.x == 0.0
    # Without the hand, the object's clearance alone passes it; turned a quarter, the
    # fingers reach along x instead, past the neighbour along y.
    assert choose_placement(spot, bag, [FLOOR], [beside_y], **geometry).footprint.x == 0.0
    turned = choose_placement(spot, bag, [FLOOR], [beside_y], hand=hand, turns=(0.0, math.pi / 2), **geometry)
    assert turned.footprint.yaw == pytest.approx(math.pi / 2)
    # The fingers of an off-centre grasp go where the grasp is, turned with the object.
    off = (0.03, 0.0, 0.022, 0.107, 0.0)
    wall = Footprint(-0.03, 0.065, 0.02, 0.02)  # beside one end of a 20 cm tray
    tray = Footprint(0.0, 0.0, 0.20, 0.065, 0.0)
    assert choose_placement(spot, tray, [FLOOR], [wall], hand=off, **geometry).footprint.x == 0.0
    with pytest.raises(PlanningError):
        choose_placement(spot, tray, [FLOOR], [wall], hand=off, turns=(math.pi,), **geometry)


def test_leave_room_first_skips_a_spot_that_would_split_the_room_for_the_next_object():
    # A 30 cm strip between two walls, candidates along it from its middle (the prototype)
    # outward: a 10 cm box at the middle leaves 10 cm gaps, too narrow for the next 12 cm
    # box. 4 cm off the middle it leaves one gap of 12.8 cm (the box and its clearances).
    walls = [Footprint(-0.2, 0.0, 0.1, 0.2), Footprint(0.2, 0.0, 0.1, 0.2)]
    xs = [0.0] + [s * 0.01 * k for k in range(1, 10) for s in (1, -1)]
    cands = _line(xs)
    small, big = Fitting(Footprint(0.0, 0.3, 0.10, 0.05), (0.0,)), Fitting(Footprint(0.0, -0.3, 0.12, 0.05), (0.0,))
    geometry = {"clearance": 0.004, "hand_clearance": 0.007, "edge_margin": 0.0, "room_margin": 0.002}
    ordered = leave_room_first(cands, small, [big], FLOOR, walls, walls, checks=20, **geometry)
    first = ordered[0].p_W[0]
    assert first == pytest.approx(0.04)
    # The others keep their order behind it.
    assert [c.p_W[0] for c in ordered[1:]] == [x for x in xs if x != first]
    # Within only the first 3 free candidates, none leaves room: the order is unchanged.
    assert leave_room_first(cands, small, [big], FLOOR, walls, walls, checks=3, **geometry) == cands
    # Nothing to do after it: the prototype first, as always.
    assert leave_room_first(cands, small, [], FLOOR, walls, walls, checks=20, **geometry) == cands


def _leave_room_first_plainly(candidates, current, later, support, obstacles, staying, *, checks, flat,
                              room_margin, **geometry):
    """`leave_room_first` as its docstring says it, one `choose_placement` at a time."""
    def first_free(item, among, around):
        try:
            return choose_placement(among, item.footprint, [support], around, turns=item.turns, hand=item.hand,
                                    hand_obstacles=[o for o in around if o not in flat], **geometry)
        except PlanningError:
            return None

    rest = list(candidates)
    for _ in range(checks):
        placed = first_free(current, rest, list(obstacles))
        if placed is None:
            break
        rest = rest[[c is placed.candidate for c in rest].index(True) + 1:]
        around = list(staying) + [placed.footprint.grown(room_margin)]
        for item in later:
            spot = first_free(item, candidates, around)
            if spot is None:
                break
            around.append(spot.footprint)
        else:
            return [placed.candidate] + [c for c in candidates if c is not placed.candidate]
    return list(candidates)


def test_leave_room_first_tests_each_fit_once_and_decides_as_the_plain_search_does():
    # The search tests every later object's fit among what stays once, and at each check
    # only against what was put down before it: the same order as the plain search, which
    # asks `choose_placement` again for everything at every check.
    rng = np.random.default_rng(5)
    geometry = {"clearance": 0.004, "hand_clearance": 0.007, "edge_margin": 0.005}
    reordered = 0
    for _ in range(150):
        region = Support("shelf", Footprint(0.0, 0.0, rng.uniform(0.15, 0.3), rng.uniform(0.15, 0.3),
                                            rng.uniform(-0.5, 0.5)), 0.2)
        cands = [PlacementCandidate(p, 1.0 - 1e-3 * k, 0.0)
                 for k, p in enumerate(rng.uniform(-0.15, 0.15, (int(rng.integers(20, 200)), 2)))]

        def fitting():
            fp = Footprint(0.0, 0.0, rng.uniform(0.03, 0.12), rng.uniform(0.02, 0.07), rng.uniform(-3, 3))
            hand = (0.0, 0.0, 0.022, fp.width + 0.04, 0.0) if rng.random() < 0.7 else None
            return Fitting(fp, (0.0, math.pi / 2) if rng.random() < 0.7 else (0.0,), hand)

        staying = [Footprint(*rng.uniform(-0.15, 0.15, 2), *rng.uniform(0.02, 0.08, 2), rng.uniform(-3, 3))
                   for _ in range(int(rng.integers(0, 7)))]
        later = [fitting() for _ in range(int(rng.integers(1, 4)))]
        moving = [f.footprint.moved(*rng.uniform(-0.15, 0.15, 2)) for f in later]
        flat = staying[:1] if staying and rng.random() < 0.5 else []
        current = fitting()
        args = (cands, current, later, region, staying + moving, staying)
        kwargs = {"checks": int(rng.integers(1, 30)), "flat": flat, "room_margin": 0.002, **geometry}
        ordered = leave_room_first(*args, **kwargs)
        assert [id(c) for c in ordered] == [id(c) for c in _leave_room_first_plainly(*args, **kwargs)]
        reordered += ordered[0] is not cands[0]
    assert reordered >= 3  # the cases include searches that moved a candidate forward


def test_a_candidate_counts_by_the_furthest_test_any_of_its_turns_reached():
    # Free as it lies but out of reach; turned a quarter it would collide: "unreachable",
    # since that is what stopped the one free pose.
    bag = Footprint(0.0, 0.0, 0.075, 0.065, 0.0)
    neighbour = Footprint(0.0, 0.072, 0.075, 0.065)  # 7 mm off as it lies, 2 mm turned
    asked = []

    def reach(fp, support):
        asked.append(fp.yaw)
        return False

    with pytest.raises(PlanningError, match=r"1 candidates: 1 unreachable\)"):
        choose_placement(_line([0.0]), bag, [FLOOR], [neighbour], reachable=reach, turns=(0.0, math.pi / 2),
                         clearance=0.004)
    assert asked == [0.0]  # the turned pose never got as far as the reach test


def test_the_geometry_taken_a_batch_at_a_time_is_the_geometry_of_all_at_once():
    # choose_placement asks where_it_fits of a growing batch of candidates at a time: each
    # candidate's answer must be, to the bit, what it is among all of them.
    from executor.motion.placement import _fits_in_order
    from executor.world.footprints import where_it_fits

    rng = np.random.default_rng(2)
    for _ in range(20):
        fp = Footprint(0, 0, rng.uniform(0.02, 0.15), rng.uniform(0.02, 0.1), rng.uniform(-3, 3))
        supports = [Support("shelf", Footprint(*rng.uniform(-0.05, 0.05, 2), 0.3, 0.25, rng.uniform(-3, 3)), 0.2),
                    Support("table", Footprint(0, 0, 0.8, 0.6, 0.0), 0.0)]
        obstacles = [Footprint(*rng.uniform(-0.3, 0.3, 2), *rng.uniform(0.02, 0.15, 2), rng.uniform(-3, 3))
                     for _ in range(6)]
        P = rng.uniform(-0.35, 0.35, size=(300, 2))
        fit = {"turns": list(rng.uniform(-3, 3, size=5)), "clearance": 0.004, "edge_margin": 0.01,
               "hand": (0.0, 0.0, 0.02, 0.12, math.pi / 2), "hand_clearance": 0.007, "hand_obstacles": obstacles[1:]}
        support_of, supported, free = where_it_fits(P, fp, supports, obstacles, **fit)
        rows = list(_fits_in_order(P, fp, supports, obstacles, first=7, **fit))
        assert len(rows) == len(P)
        for i, (support_index, supported_i, free_i) in enumerate(rows):
            assert support_index == support_of[i]
            assert np.array_equal(supported_i, supported[i]) and np.array_equal(free_i, free[i])


def test_where_it_fits_says_what_the_footprint_tests_say_of_near_and_far_obstacles():
    # Obstacles out of reach of every candidate are skipped: the answers must still be the
    # footprint tests' for the object and for the fingers beside it.
    from executor.world.footprints import where_it_fits

    rng = np.random.default_rng(3)
    fp = Footprint(0, 0, 0.1, 0.04, 0.3)
    table = Support("table", Footprint(0, 0, 2.0, 2.0, 0.0), 0.0)
    hand = (0.0, 0.0, 0.02, 0.1, math.pi / 2)
    for _ in range(30):
        obstacles = [Footprint(*rng.uniform(-0.6, 0.6, 2), *rng.uniform(0.02, 0.15, 2), rng.uniform(-3, 3))
                     for _ in range(8)]
        P = rng.uniform(-0.3, 0.3, size=(40, 2))
        turns = [0.0, 1.0]
        _, supported, free = where_it_fits(P, fp, [table], obstacles, turns=turns, clearance=0.004,
                                           edge_margin=0.01, hand=hand, hand_clearance=0.007)
        assert supported.all()
        for i in range(len(P)):
            for j, turn in enumerate(turns):
                placed = fp.moved(P[i, 0], P[i, 1], fp.yaw + turn)
                c, s = math.cos(placed.yaw), math.sin(placed.yaw)
                fingers = Footprint(placed.x + c * hand[0] - s * hand[1], placed.y + s * hand[0] + c * hand[1],
                                    hand[2], hand[3], placed.yaw + hand[4])
                clear = not any(placed.overlaps(o, clearance=0.004) or fingers.overlaps(o, clearance=0.007)
                                for o in obstacles)
                assert free[i, j] == clear
