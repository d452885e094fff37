"""Arranging (a placement strategy): where to put an object so that the next objects
still to do, carried by other arms, each find a spot their arm reaches after it."""

import dataclasses
import itertools

from executor.execution.grasp import ArmOption, Carrier, carriers_of, hand_of, reaches_place
from executor.execution.state import Execution
from executor.motion.grasping import ObjectEstimate
from executor.motion.placement import Placement, PlacementCandidate, choose_placement
from executor.motion.planning import PlanningError
from executor.world.footprints import Support
from executor.world.tasks import ShelfPose


def arrange(
    run: Execution,
    estimate: ObjectEstimate,
    options: list[ArmOption],
    others: list[ObjectEstimate],
    shelf: ShelfPose,
    candidates: list[PlacementCandidate],
    support: Support,
) -> Placement | None:
    """Where to put the object so that the next objects still to do fit after it, each
    at a spot that an arm able to take it reaches: the object's spot in the first order
    of them that fits them all, put down in thought one after another at the first free
    spot an arm reaches (its place pose by IK, a cheap screen); None when nothing is
    still to do, when the next objects are carried by the same arms as this one (then
    room alone decides, `place.order_for_room`), or when no order fits them all.

    Room alone is not enough where the arms reach different parts of the region: the
    first object put down on the half of the shelf that only the arm holding the next
    one reaches leaves the next no spot, though the other way round both fit.
    """
    pp = run.params.placement
    pending = {t.belief.id for t in run.pending if t.belief is not None}
    later = [o for o in others if o.belief_id in pending][: max(pp.arrange_objects - 1, 0)]
    if not later:
        return None
    everything = [estimate] + others
    carriers = {estimate.belief_id: [Carrier(o.arm, o.grasp, o.q_lift) for o in options]}
    for item in later:
        carriers[item.belief_id] = carriers_of(run, item, [o for o in everything if o is not item], shelf)
    # Objects carried by the same arms reach the same spots: room alone (`place.order_for_room`)
    # decides among them; one that no arm takes holds no spot.
    arms = {o.arm for o in options}
    items = [estimate] + [o for o in later if carriers[o.belief_id]
                          and {c.arm for c in carriers[o.belief_id]} != arms]
    if len(items) < 2:
        return None
    fixtures = run.rules.fixture_obstacles(support, shelf)

    def put(item: ObjectEstimate, moved: dict[str, ObjectEstimate]) -> Placement:
        # The first free spot an arm that takes `item` reaches, the objects of `moved`
        # where they were put down in thought, the others where they are.
        around = [moved.get(o.belief_id, o) for o in everything if o.belief_id != item.belief_id]
        obstacles = [o.footprint() for o in around] + fixtures
        arms = carriers[item.belief_id]
        return choose_placement(
            candidates, item.footprint(), [support], obstacles,
            reachable=lambda placed, sup: reaches_place(run, arms, item, placed, sup, around, shelf),
            max_reach_checks=pp.arrange_reach_checks, turns=run.rules.turns(item, support, around),
            **run.rules.fit(hand_of(run, arms), obstacles, support, shelf))

    try:
        # A next object whose arms reach no free spot even before anything moves (it
        # needs a relay, or the region is full) fails every order: the usual search
        # decides. The object being placed is tried alone by the first order.
        for item in items[1:]:
            put(item, {})
    except PlanningError:
        return None
    for order in itertools.permutations(items):
        moved: dict[str, ObjectEstimate] = {}
        spots: dict[str, Placement] = {}
        try:
            for item in order:
                spots[item.belief_id] = spot = put(item, moved)
                moved[item.belief_id] = dataclasses.replace(
                    item, p_W=(spot.footprint.x, spot.footprint.y), yaw=spot.footprint.yaw,
                    support=support.name, support_z=support.z)
        except PlanningError:
            if not moved:
                return None  # the object being placed fits nowhere its arms reach
            continue
        return spots[estimate.belief_id]
    return None
