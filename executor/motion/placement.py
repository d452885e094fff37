"""Placement targets: where to put an object so that it satisfies hE.

Candidates start at the prototypes of hE's location models and go outward in order of
decreasing activation: each location model (robot frame, or the shelf's frame mapped
through the perceived shelf pose) is sampled uniformly in its own PCA box, every sample is
scored by all of hE's location terms, non-members are dropped, and the rest are ranked
by mean activation. `choose_placement` walks that list and rejects poses whose footprint
(or the fingers' beside it, when the hand is given) collides with other objects or
fixtures, overhangs its support (table or shelf top), or that the robot cannot reach,
counting each reason so a failure can say why.
"""

import dataclasses
from collections.abc import Callable, Iterator, Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from executor.motion.planning import PlanningError
from executor.world.footprints import Footprint, Pose2, Support, from_frame, to_frame, where_it_fits
from learning.goal import GoalTerm

FloatArray = npt.NDArray[np.float64]

# `choose_placement` checks the geometry of this many candidates first, then twice as many
# at a time, until one fits.
FIRST_BATCH = 32


@dataclasses.dataclass(frozen=True)
class PlacementCandidate:
    """A target point with its hE score."""

    p_W: FloatArray
    activation: float
    margin: float


def location_terms(expectations: Sequence[GoalTerm]) -> list[GoalTerm]:
    """hE's terms that say where an object must end: its location terms, but "anywhere" (the
    general concept: the place is modelled in the other frame), which neither bounds nor
    ranks a placement."""
    return [t for t in expectations if t.percept in ("location", "shelf_location") and not t.is_general]


def _in_world(term: GoalTerm, p_F: FloatArray, shelf_pose: Pose2 | None) -> FloatArray | None:
    if term.percept == "location":
        return p_F
    return None if shelf_pose is None else from_frame(shelf_pose, p_F)


def _score(terms: Sequence[GoalTerm], p_W: FloatArray, shelf_pose: Pose2 | None) -> tuple[FloatArray, FloatArray]:
    """Mean activation (0 for non-members of any term) and max margin of world points."""
    activation = np.zeros((len(terms), len(p_W)))
    margin = np.zeros((len(terms), len(p_W)))
    for k, t in enumerate(terms):
        values = p_W if t.percept == "location" else to_frame(shelf_pose, p_W)
        activation[k] = t.model.activation(values)
        margin[k] = t.model.margin(values)
    mean = np.where(np.all(activation > 0, axis=0), activation.mean(axis=0), 0.0)
    return mean, margin.max(axis=0)


def satisfies_placement(expectations: Sequence[GoalTerm], p_W: npt.ArrayLike, shelf_pose: Pose2 | None) -> npt.NDArray[np.bool_]:
    """Which points (n, 2) in W satisfy every location term of hE (all False without one):
    where an object set down would satisfy hE as far as placing decides."""
    terms = location_terms(expectations)
    P = np.atleast_2d(np.asarray(p_W, dtype=np.float64))
    if not terms or (shelf_pose is None and any(t.percept != "location" for t in terms)):
        return np.zeros(len(P), dtype=bool)
    return _score(terms, P, shelf_pose)[1] <= 1.0


def placement_candidates(
    expectations: Sequence[GoalTerm],
    shelf_pose: Pose2 | None,
    *,
    rng: np.random.Generator,
    samples_per_model: int = 300,
) -> list[PlacementCandidate]:
    """Target points satisfying every location term of hE, best (most prototypical) first.

    Args:
        expectations: hE's terms (non-location terms cannot be changed by placing and are
            ignored here).
        shelf_pose: the perceived shelf pose (x, y, yaw), needed for shelf-frame terms.
        rng: seeded generator for the samples.
        samples_per_model: uniform samples drawn in each model's PCA box.

    Returns:
        Candidates ordered by decreasing mean activation; the prototypes come first when
        they satisfy every term.
    """
    terms = location_terms(expectations)
    if not terms:
        raise PlanningError("place", "the goal expects no location, so there is nowhere to place the object")
    if shelf_pose is None and any(t.percept == "shelf_location" for t in terms):
        raise PlanningError("place", "the goal expects a place relative to the shelf, but the shelf was not seen")
    points = []
    for t in terms:
        box = rng.uniform(-1.0, 1.0, (samples_per_model, 2)) * t.model.tau_
        local = np.vstack([t.model.mean_, t.model.mean_ + box @ t.model.components_])
        points.append(_in_world(t, local, shelf_pose))
    P = np.vstack(points)
    activation, margin = _score(terms, P, shelf_pose)
    keep = activation > 0
    order = np.argsort(-activation[keep], kind="stable")
    P, activation, margin = P[keep][order], activation[keep][order], margin[keep][order]
    return [PlacementCandidate(P[k].copy(), float(activation[k]), float(margin[k])) for k in range(len(P))]


@dataclasses.dataclass(frozen=True)
class Placement:
    """A chosen placement and what was rejected before it.

    Attributes:
        footprint: the object's footprint at the target.
        support: the surface it will rest on.
        candidate: the target point and its hE score.
        rejected: counts of rejected candidates by reason.
    """

    footprint: Footprint
    support: Support
    candidate: PlacementCandidate
    rejected: dict[str, int]


def choose_placement(
    candidates: Sequence[PlacementCandidate],
    footprint: Footprint,
    supports: Sequence[Support],
    obstacles: Sequence[Footprint],
    *,
    reachable: Callable[[Footprint, Support], bool] | None = None,
    clearance: float = 0.015,
    edge_margin: float = 0.01,
    max_reach_checks: int = 40,
    turns: Sequence[float] = (0.0,),
    hand: tuple[float, float, float, float, float] | None = None,
    hand_clearance: float = 0.0,
    hand_obstacles: Sequence[Footprint] | None = None,
) -> Placement:
    """The first candidate whose footprint is supported, free and reachable.

    Args:
        candidates: target points, best first (from `placement_candidates`).
        footprint: the object's footprint (its centre is ignored; its yaw is kept, turned
            by each of `turns` in order at every candidate).
        supports: surfaces, most specific first (the shelf top before the table): a target
            rests on the first support whose top contains it.
        obstacles: footprints the object must keep `clearance` from (other objects, the
            shelf's base when the target is on the table).
        reachable: whether the robot can place there (e.g. inverse kinematics); checked
            last, being the most expensive.
        clearance: minimum gap to obstacles (m).
        edge_margin: how far inside its support's edges the footprint must stay (m).
        max_reach_checks: give up after this many unreachable candidates.
        turns: yaw offsets (rad) tried at each candidate, in order (e.g. (0, pi/2) to
            turn a long object that does not fit as it lies).
        hand: the open fingers' rectangle (x, y, length, width, yaw) in the object's
            footprint frame (`Grasp.hand_footprint`): it must keep `hand_clearance` from the
            obstacles too. Without it, `clearance` alone must leave the fingers room.
        hand_clearance: least gap (m) between the fingers and the obstacles.
        hand_obstacles: what the fingers must keep clear of (default: `obstacles`); not a
            flat fixture such as the shelf's marker, which they pass above.

    Raises:
        PlanningError: no candidate passed, with the count of each reason (a candidate
            counts once, by the furthest test one of its turns reached: unreachable when a
            turn was free but out of reach, else collides when a turn was on its support).
    """
    rejected = {"collides": 0, "overhangs": 0, "unreachable": 0}
    if not candidates:
        raise PlanningError("place", "no free placement inside the goal's region (0 candidates)")
    # The cheap geometry of the candidates at every turn, a growing batch at a time in
    # their order (the first free one is usually among the first); reachability (IK) is
    # asked, in order, only where the footprint is supported and free.
    P = np.array([c.p_W for c in candidates], dtype=np.float64).reshape(-1, 2)
    fits = _fits_in_order(P, footprint, supports, obstacles, first=FIRST_BATCH, turns=turns, clearance=clearance,
                          edge_margin=edge_margin, hand=hand, hand_clearance=hand_clearance,
                          hand_obstacles=hand_obstacles)
    # A candidate counts once, by the furthest test any of its turns reached.
    # The search gives up after `max_reach_checks` candidates whose last turn was out of reach.
    stages = ("overhangs", "collides", "unreachable")
    gave_up = 0
    for cand, (support_index, supported, free) in zip(candidates, fits):
        reached = last = 0
        for j, turn in enumerate(turns):
            if not supported[j]:
                last = 0
                continue
            if not free[j]:
                reached, last = max(reached, 1), 1
                continue
            support = supports[support_index]
            placed = footprint.moved(float(cand.p_W[0]), float(cand.p_W[1]), footprint.yaw + turn)
            if reachable is not None and not reachable(placed, support):
                reached = last = 2
                continue
            return Placement(placed, support, cand, rejected)
        rejected[stages[reached]] += 1
        gave_up += last == 2
        if gave_up >= max_reach_checks:
            break
    detail = ", ".join(f"{n} {reason}" for reason, n in rejected.items() if n)
    raise PlanningError(
        "place",
        f"no free placement inside the goal's region ({len(candidates)} candidates"
        + (f": {detail}" if detail else "")
        + ")",
    )


def _fits_in_order(
    P: FloatArray, footprint: Footprint, supports: Sequence[Support], obstacles: Sequence[Footprint], *,
    first: int, **fit: Any,
) -> Iterator[tuple[int, npt.NDArray[np.bool_], npt.NDArray[np.bool_]]]:
    """`where_it_fits` of each point of P in order (its support's index, and per turn
    whether it is supported and free), computed for `first` points, then twice as many,
    and so on: each point's answer is its own, so a caller that stops early is spared the
    rest."""
    start, size = 0, first
    while start < len(P):
        stop = min(start + size, len(P))
        yield from zip(*where_it_fits(P[start:stop], footprint, supports, obstacles, **fit))
        start, size = stop, 2 * size


@dataclasses.dataclass(frozen=True)
class Fitting:
    """An object to fit somewhere: its footprint (the centre is ignored), the yaw offsets
    to try, and its open fingers (`choose_placement`'s `hand`)."""

    footprint: Footprint
    turns: Sequence[float]
    hand: tuple[float, float, float, float, float] | None = None


def leave_room_first(
    candidates: Sequence[PlacementCandidate],
    current: Fitting,
    later: Sequence[Fitting],
    support: Support,
    obstacles: Sequence[Footprint],
    staying: Sequence[Footprint],
    *,
    clearance: float,
    hand_clearance: float,
    edge_margin: float,
    room_margin: float,
    checks: int,
    flat: Sequence[Footprint] = (),
) -> list[PlacementCandidate]:
    """`candidates` with the first one that leaves room for the `later` objects moved
    to the front (the rest in their order); unchanged when none among the first `checks`
    free ones does.

    Prototype first is greedy: the first object put at the centre of a small region can
    split the room left into gaps too narrow for the next. Here the later objects are put
    down in thought after it, in order, each at its own first free candidate as it will
    be, with geometry only (no IK).

    Args:
        candidates: the goal's targets, best first.
        current: the object to place now.
        later: the objects to place after it, in order.
        support: the surface they go on.
        obstacles: what the current object must keep clear of now (every other object,
            the fixtures).
        staying: what stays where it is (`obstacles` without the later objects, which
            will have moved).
        clearance, hand_clearance, edge_margin: as in `choose_placement`.
        room_margin: the current object is taken as this much larger on every side when
            the later ones are fitted (it lands a few millimetres off its target).
        checks: how many free candidates of the current object are tried.
        flat: the obstacles the fingers pass above (`choose_placement`'s `hand_obstacles`
            are the others).
    """
    if not later or checks <= 0:
        return list(candidates)
    geometry = {"clearance": clearance, "hand_clearance": hand_clearance, "edge_margin": edge_margin}
    P = np.array([c.p_W for c in candidates], dtype=np.float64).reshape(-1, 2)

    def fits(item: Fitting, rows: npt.NDArray[np.int64], around: Sequence[Footprint]) -> npt.NDArray[np.bool_]:
        # (len(rows), turns): supported and clear of `around`, as `choose_placement` tests it.
        _, supported, free = where_it_fits(P[rows], item.footprint, [support], around, turns=item.turns,
                                           hand=item.hand, hand_obstacles=[o for o in around if o not in flat],
                                           **geometry)
        return supported & free

    def at_first(item: Fitting, rows: npt.NDArray[np.int64], ok: npt.NDArray[np.bool_]) -> Footprint | None:
        # The footprint at the first row with a fitting turn, at its first such turn.
        hit = np.flatnonzero(ok.any(axis=1))
        if not len(hit):
            return None
        k = int(hit[0])
        turn = item.turns[int(np.argmax(ok[k]))]
        i = int(rows[k])
        return item.footprint.moved(float(P[i, 0]), float(P[i, 1]), item.footprint.yaw + turn)

    # What stays is the same at every check: each object's fit among it is tested once, and
    # only against what was put down in thought before it at each check (the test is one
    # obstacle at a time, so the two parts together are the whole test).
    everything = np.arange(len(P))
    current_ok = fits(current, everything, obstacles)
    hopeful = []
    for item in later:
        ok = fits(item, everything, staying)
        rows = np.flatnonzero(ok.any(axis=1))
        hopeful.append((rows, ok[rows]))
    for at in np.flatnonzero(current_ok.any(axis=1))[:checks]:
        # The current object's next free candidate, as `choose_placement` would take it.
        placed = at_first(current, np.array([at]), current_ok[at:at + 1])
        around = [placed.grown(room_margin)]
        for item, (rows, among_staying) in zip(later, hopeful):
            spot = at_first(item, rows, among_staying & fits(item, rows, around)) if len(rows) else None
            if spot is None:
                break
            around.append(spot)
        else:
            return [candidates[at]] + [c for i, c in enumerate(candidates) if i != at]
    return list(candidates)
