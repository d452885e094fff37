"""How much room a scene's target has for the work: what bounds an execution's success.

At the start of an execution the selected objects are put down one after another in
thought, each at the first free spot of a region, with geometry only: the perceived
footprints, the fingers' room across the grasp, the support's edge and the fixtures; no
reach and no motion. Done once in the learned goal's region (its placement candidates, in
the executor's order) and once in the task's true region (the spots deep enough inside it
to be graded clearly, deepest first), it separates the objects that fail at "place" because
the learned region is full from those that fail for other reasons, and shows how much of
the shortfall the learned region's size explains rather than the scene's.

An estimate, not a proof: putting objects down first-free, in the work's order, may fit
fewer than a cleverer arrangement would.

`scene_room` does the same for a layout before it is executed, from the simulator's ground
truth (the objects' true footprints, the task's true work): the check that keeps scenes
whose true region cannot hold their work out of an evaluation (`executor.experiments.evaluation`).
"""

import dataclasses
import itertools
from typing import TYPE_CHECKING, Any

import numpy as np

from executor.motion.grasping import ObjectEstimate
from executor.motion.placement import PlacementCandidate, choose_placement
from executor.motion.placement_rules import PlacementRules
from executor.motion.planning import PlanningError
from executor.world.footprints import Footprint, Support
from executor.world.layout import Layout, resting_footprint
from executor.world.tasks import ObjectTruth, Region, ShelfPose, in_task, satisfies, true_region

if TYPE_CHECKING:
    from executor.world.scenario import Scenario


@dataclasses.dataclass(frozen=True)
class Room:
    """How many of a scene's selected objects fit, put down in thought.

    Attributes:
        objects: the selected objects.
        learned_region: how many fit in the learned goal's region.
        true_region: how many fit in the task's true region, each at least the clearly
            distance inside it.
    """

    objects: int
    learned_region: int
    true_region: int

    def to_json(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def true_region_candidates(area: Region, *, depth: float, step: float = 0.005) -> list[PlacementCandidate]:
    """Spots on a `step` grid at least `depth` (m) inside `area`, deepest first (their
    activation is the depth; their margin is 0, as hE is not asked)."""
    lo, hi = area.bounds()
    grid = np.stack(np.meshgrid(np.arange(lo[0], hi[0], step), np.arange(lo[1], hi[1], step), indexing="ij"), axis=-1)
    points = grid.reshape(-1, 2)
    d = np.asarray(area.signed_distance(points))
    points, d = points[d >= depth], d[d >= depth]
    order = np.argsort(-d, kind="stable")
    return [PlacementCandidate(points[k].copy(), float(d[k]), 0.0) for k in order]


def fit_in_turn(
    rules: PlacementRules,
    ids: list[str],
    estimates: dict[str, ObjectEstimate],
    candidates: list[PlacementCandidate],
    support: Support,
    shelf: ShelfPose,
) -> int:
    """How many of `ids` fit on `support`, each put at the first free candidate with the
    executor's clearances and turns, the earlier ones staying where they were put."""
    if not candidates:
        return 0
    footprints: dict[str, Footprint] = {k: e.footprint() for k, e in estimates.items()}
    fixtures = rules.fixture_obstacles(support, shelf)
    fitted = 0
    for belief_id in ids:
        estimate = estimates[belief_id]
        obstacles = [fp for k, fp in footprints.items() if k != belief_id] + fixtures
        turns = rules.turns(estimate, support, [e for k, e in estimates.items() if k != belief_id])
        try:
            placement = choose_placement(candidates, estimate.footprint(), [support], obstacles, turns=turns,
                                         **rules.fit(rules.presumed_hand(estimate), obstacles, support, shelf))
        except PlanningError:
            continue
        footprints[belief_id] = placement.footprint
        fitted += 1
    return fitted


def scene_room(rules: PlacementRules, layout: Layout, task: str, *, depth: float) -> Room:
    """Ground truth: how many of a layout's true work (the objects in the task and not yet
    satisfying it) fit its true region, put down in thought as `Room.true_region` is (in
    the order, and from the edge or the middle, that fits the most), from the objects'
    true footprints, each spot at least `depth` (m) inside the region. `learned_region` is
    not asked here and is 0."""
    scenario = rules.scenario
    spec = scenario.task(task)
    shelf = layout.shelf
    truths = layout.truths(scenario)
    margin = rules.grasp.extent_margin
    estimates = {t.name: _truth_estimate(t, scenario, layout.supports[t.name], margin) for t in truths}
    work = [t.name for t in truths if in_task(t, spec, scenario, shelf) and not satisfies(t, spec, scenario, shelf)]
    support = rules.supports(shelf)["shelf" if spec.target == "shelf_top" else "table"]
    spots = true_region_candidates(true_region(spec, scenario, shelf), depth=depth)
    # First-free in one order can block a spot another order leaves, and the deepest spot
    # first can split the region where one against its edge would not: both ways round,
    # every order of the work (a handful of objects) until one fits them all.
    best = 0
    for ranked, order in itertools.product((spots, spots[::-1]), itertools.permutations(work)):
        best = max(best, fit_in_turn(rules, list(order), estimates, ranked, support, shelf))
        if best == len(work):
            break
    return Room(objects=len(work), learned_region=0, true_region=best)


def _truth_estimate(truth: ObjectTruth, scenario: "Scenario", support: str, margin: float) -> ObjectEstimate:
    """The object as manipulation would see it were perception exact (ground truth), its
    footprint grown by `margin` on each side as `estimate_object` grows it."""
    kind = scenario.kinds[truth.kind]
    length, width, yaw = resting_footprint(kind, truth.X_WO)
    support_z = scenario.table.top_z + (scenario.shelf.height if support == "shelf" else 0.0)
    return ObjectEstimate(
        belief_id=truth.name,
        p_W=(float(truth.X_WO[0, 3]), float(truth.X_WO[1, 3])),
        yaw=yaw,
        length=length + 2 * margin,
        width=width + 2 * margin,
        grip_width=width,
        grip_length=length,
        height=float(np.abs(truth.X_WO[2, :3]) @ np.asarray(kind.size)),
        support=support,
        support_z=support_z,
    )
