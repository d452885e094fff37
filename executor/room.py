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
"""

import dataclasses
from typing import TYPE_CHECKING, Any

import numpy as np

from executor.grasping import ObjectEstimate
from executor.placement import Footprint, PlacementCandidate, Support, choose_placement
from executor.planning import PlanningError
from executor.tasks import Region, ShelfPose

if TYPE_CHECKING:
    from executor.execution import _Execution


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
    run: "_Execution",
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
    fixtures = run.fixture_obstacles(support, shelf)
    fitted = 0
    for belief_id in ids:
        estimate = estimates[belief_id]
        obstacles = [fp for k, fp in footprints.items() if k != belief_id] + fixtures
        turns = run.turns(estimate, support, [e for k, e in estimates.items() if k != belief_id])
        try:
            placement = choose_placement(candidates, estimate.footprint(), [support], obstacles, turns=turns,
                                         **run.fit(run.presumed_hand(estimate), obstacles, support, shelf))
        except PlanningError:
            continue
        footprints[belief_id] = placement.footprint
        fitted += 1
    return fitted
