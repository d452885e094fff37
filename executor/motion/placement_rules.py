"""The geometry of putting objects down: the supports and their fixtures, the turns tried,
the clearances and the fingers' room, from the scenario and the placement parameters alone.

An execution follows these rules (`executor.execution`), and so does the check of a scene's
room before it is executed (`executor.execution.room.scene_room`).
"""

import dataclasses
import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from executor.motion.grasping import Grasp, GraspError, GraspParams, ObjectEstimate, grasp_candidates
from executor.world.footprints import Footprint, Support, from_frame
from executor.world.tasks import ShelfPose, marker_polygon

FloatArray = npt.NDArray[np.float64]


@dataclasses.dataclass(frozen=True)
class PlacementParams:
    """How placement targets are chosen.

    Attributes:
        samples_per_model: uniform samples drawn in each location model's PCA box.
        max_margin: only targets with hE margin r at most this are used, so that the object
            lands inside the learned region (perception and placement err by mm).
        preferred_margin: targets with r at most this are tried first (graded clearly).
        clearance: least gap (m) between the placed footprint and other objects' or fixtures'.
        hand_clearance: least gap (m) between the open fingers, as they let go beside the
            placed object, and other objects or fixtures (above the IK's minimum distance,
            so that a spot that passes is one IK can reach without touching).
        edge_margin: how far inside its support's edges the footprint stays (m).
        max_reach_checks: unreachable candidates tried before giving up.
        reach_checks_before_relay: the same when only one arm reaches the object and the
            other might take it from a relay spot. Where that one arm carried the object to
            the goal itself, it reached one of the first three candidates it tried (at most
            2 unreachable before it, in all 41 such plans: the bench's first plans of 12
            scenes and every plan of 6 evaluated scenes, of each of T1-T5); each of the 57
            that relayed spent 6 checks, 3 of them now spared, on spots out of its reach.
        similar_reach: when one arm reaches a candidate, another is tried too only if its
            shoulder is at most this much farther from it (m); the shorter motion decides.
        relay_margin: a relay spot is chosen only when the onward placement fits with the
            object's footprint grown by this (m) on every side. 0 by default: the onward
            placement is planned afresh from where the relayed object is seen, and a grown
            footprint refused relays to a goal with just the room for the object (in 20
            scenes each, 4 of T4's 60 objects and 1 of T2's 18).
        relay_onward_checks: relay spots whose onward placement is checked before the
            search gives up.
        relay_grid: spacing (m) of the grid of relay spots over each support. At 1.5 cm a
            tea bag that only the left arm takes found no spot from which the right arm
            takes it on (T2, seed 12); at 1 cm it does.
        max_turns: how many yaws are tried at each candidate (see `turns`): the object as
            it lies, squared with its support's edges, alongside its neighbours, every 30°.
        room_checks: how many free candidates are checked for leaving room for the objects
            still to be placed (see `executor.execution.place.order_for_room`); 0 takes the
            first free one.
        room_margin: in that check, the object placed is taken as this much larger on every
            side (m): it lands, and is seen, a few millimetres off its target.
        arrange_objects: how many objects (the one being placed, then those still to do)
            are arranged together in the goal's region, each where an arm that can take it
            reaches (see `executor.execution.arrange`); 1 places each on its own. Each one
            more multiplies the orders tried.
        arrange_reach_checks: in that arrangement, free spots whose reach is checked for
            each object before the order is given up.
        aside_margin: a bystander moved out of the way (`ExecutionParams.make_room`) is put
            down this far (m) beyond hE's region and beyond the selected objects' footprints
            (the fingers' room is about 2 cm).
        aside_candidates: bystanders checked, each time room is made, for whether moving
            them would help (a placement check, or grasp IK, each).
    """

    samples_per_model: int = 500
    max_margin: float = 0.97
    preferred_margin: float = 0.7
    clearance: float = 0.004
    hand_clearance: float = 0.007
    edge_margin: float = 0.01
    max_reach_checks: int = 25
    reach_checks_before_relay: int = 3
    similar_reach: float = 0.1
    relay_margin: float = 0.0
    relay_onward_checks: int = 3
    relay_grid: float = 0.01
    max_turns: int = 10
    room_checks: int = 40
    room_margin: float = 0.006
    arrange_objects: int = 2
    arrange_reach_checks: int = 5
    aside_margin: float = 0.03
    aside_candidates: int = 3


class PlacementRules:
    """The geometry of putting objects down, from the scenario and the placement and grasp
    parameters alone: the supports and their fixtures, the turns tried, the clearances and
    the fingers' room. An execution follows these rules, and so does the check of a
    scene's room before it is executed (`executor.execution.room.scene_room`).

    Args:
        scenario: the world.
        placement: how placements are chosen (clearances, turns).
        grasp: grasp geometry (the fingers' room).
    """

    def __init__(self, scenario: Any, placement: PlacementParams, grasp: GraspParams) -> None:
        self.scenario = scenario
        self.placement = placement
        self.grasp = grasp

    def supports(self, shelf: ShelfPose) -> dict[str, Support]:
        """The surfaces objects rest on: the perceived shelf top and the table."""
        table = self.scenario.table
        return {
            "shelf": Support("shelf", Footprint(shelf.x, shelf.y, *self.scenario.shelf.size, shelf.yaw),
                             table.top_z + self.scenario.shelf.height),
            "table": Support("table", Footprint(table.center_xy[0], table.center_xy[1], *table.size), table.top_z),
        }

    def fixture_obstacles(self, support: Support, shelf: ShelfPose) -> list[Footprint]:
        """What a footprint on `support` must keep clear of besides the objects: the
        shelf's base on the table, the marker on the shelf (which perception needs to see)."""
        if support.name == "table":
            return [Footprint(shelf.x, shelf.y, *self.scenario.shelf.size, shelf.yaw)]
        return [_marker_footprint(self.scenario, shelf)]

    def flat_fixtures(self, support: Support, shelf: ShelfPose) -> list[Footprint]:
        """The fixtures on `support` that the fingers pass above: the shelf's marker."""
        return [] if support.name == "table" else [_marker_footprint(self.scenario, shelf)]

    def fit(self, hand: tuple[float, float, float, float, float] | None, obstacles: Sequence[Footprint],
            support: Support, shelf: ShelfPose) -> dict[str, Any]:
        """`choose_placement`'s geometric keywords: clearances, edge margin, the fingers and
        what they must clear (`obstacles` but the flat fixtures of `support`)."""
        pp = self.placement
        flat = self.flat_fixtures(support, shelf)
        return {"clearance": pp.clearance, "edge_margin": pp.edge_margin, "hand": hand,
                "hand_clearance": pp.hand_clearance, "hand_obstacles": [o for o in obstacles if o not in flat]}

    def presumed_hand(self, estimate: ObjectEstimate) -> tuple[float, float, float, float, float] | None:
        """The fingers of the object's first grasp (for an object not planned yet)."""
        try:
            grasp = grasp_candidates(estimate, self.grasp)[0]
        except GraspError:
            return None
        return grasp.hand_footprint(self.release_opening(grasp))

    def release_opening(self, grasp: Grasp) -> float:
        """How far the fingers open to let go of the object: no wider than at the grasp."""
        return min(grasp.opening, grasp.across + 2 * self.grasp.release_clearance)

    def open_hand(self, grasps: Sequence[Grasp]) -> tuple[float, float, float, float, float] | None:
        """The open fingers' rectangle in the object's frame for `grasps` (the widest when
        they differ), or None without a grasp."""
        hands = [grasp.hand_footprint(self.release_opening(grasp)) for grasp in grasps]
        return max(hands, key=lambda h: h[3]) if hands else None

    def turns(self, estimate: ObjectEstimate, support: Support, others: Sequence[ObjectEstimate] = ()) -> list[float]:
        """Yaw offsets tried at each candidate: the object as it lies, then squared with
        its support's edges (either way), then alongside the objects on that support
        (either way), then every 30 degrees. A long object in a crowded region may fit
        only one way: lined up with the edge or with its neighbour."""
        top = support.top
        beside = [o.yaw for o in others if o.support == support.name]
        yaws = [estimate.yaw, top.yaw, top.yaw + math.pi / 2]
        yaws += [y + k * math.pi / 2 for y in beside for k in (0, 1)]
        yaws += [top.yaw + k * math.pi / 6 for k in range(1, 6) if k != 3]
        turns: list[float] = []
        for yaw in yaws:
            turn = round(_half_turn(yaw - estimate.yaw), 3)
            # The footprint is symmetric: turns half a turn apart, or nearly equal, are one.
            if all(abs(_half_turn(turn - t)) > 0.05 for t in turns):
                turns.append(turn)
        return turns[: self.placement.max_turns]


def support_grid(support: Support, spacing: float) -> FloatArray:
    """Points (n, 2) in W of a grid over a support's top, `spacing` apart."""
    top = support.top
    u = np.arange(-0.5 * top.length, 0.5 * top.length + 1e-9, spacing)
    v = np.arange(-0.5 * top.width, 0.5 * top.width + 1e-9, spacing)
    return from_frame(top.pose, np.array([[a, b] for a in u for b in v]))


def _half_turn(angle: float) -> float:
    """An angle wrapped to (-pi/2, pi/2]: a footprint turned by pi is the same footprint."""
    wrapped = math.remainder(angle, math.pi)
    return math.pi / 2 if wrapped == -math.pi / 2 else wrapped


def _marker_footprint(scenario: Any, shelf: ShelfPose) -> Footprint:
    corners = marker_polygon(scenario, shelf)
    centre = corners.mean(axis=0)
    along_x, along_y = scenario.shelf.marker_size
    return Footprint(float(centre[0]), float(centre[1]), along_x, along_y, shelf.yaw)
