"""Following perceived objects between perceptions: a track per object, matched to each
new perception's beliefs by where the object is expected and how it looks."""

import dataclasses
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt
from scipy.optimize import linear_sum_assignment

from perception.state import Belief, WorldState

FloatArray = npt.NDArray[np.float64]


@dataclasses.dataclass
class Track:
    """One perceived object followed through the execution (mutable).

    After a failed grasp the object may lie anywhere the hand carried it: `carried_xy`
    holds the start and end of that way until the object is seen again."""

    id: str
    appearance: FloatArray
    expected_xy: FloatArray
    belief: Belief | None
    truth: str | None
    moved: bool = False
    # The way the hand carried it: (k, 2) points in W, in order (k >= 2), or None.
    carried_xy: npt.ArrayLike | None = None

    def distance(self, p_xy: FloatArray) -> float:
        """How far `p_xy` lies from where the object is expected (or from the way it was carried)."""
        d = float(np.hypot(*(p_xy - self.expected_xy)))
        if self.carried_xy is not None:
            way = np.asarray(self.carried_xy, dtype=np.float64)
            a, ab = way[:-1], np.diff(way, axis=0)
            s = np.clip(np.einsum("ij,ij->i", p_xy - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-12), 0, 1)
            d = min(d, float(np.min(np.hypot(*(p_xy - a - s[:, None] * ab).T))))
        return d


def track_of(belief: Belief, truth: str | None) -> Track:
    """A new track of a perceived object, expected where it is seen; `truth` is the
    simulator's name for it (grading only)."""
    return Track(belief.id, _appearance(belief), np.asarray(belief.values["location"], dtype=np.float64).copy(),
                 belief, truth)


def _appearance(belief: Belief) -> FloatArray:
    """Percepts that do not change when an object is moved: its size and colour."""
    parts = [belief.values[p] for p in ("width", "height", "hue") if p in belief.values]
    return np.concatenate(parts) if parts else np.zeros(0)


def _appearance_cost(a: FloatArray, b: FloatArray) -> float:
    if len(a) != len(b) or len(a) < 2:
        return 0.0
    # Sizes in cm, the hue histogram's L1 distance in units of 0.4 (a different colour is ~2).
    return float(np.abs(a[:2] - b[:2]).sum() / 0.01 + np.abs(a[2:] - b[2:]).sum() / 0.4)


def match_tracks(tracks: Sequence[Track], state: WorldState, *, gate: float = 0.06) -> None:
    """Assign the state's beliefs to the tracks (by expected place and appearance, each
    within `gate` m of where its track expects it); a track left without one has lost sight."""
    beliefs = list(state.beliefs)
    for track in tracks:
        track.belief = None
    if not beliefs or not tracks:
        return
    cost = np.full((len(tracks), len(beliefs)), 1e6)
    for i, track in enumerate(tracks):
        for j, belief in enumerate(beliefs):
            d = track.distance(np.asarray(belief.values["location"], dtype=np.float64))
            a = _appearance_cost(track.appearance, _appearance(belief))
            if d <= gate and a <= 4.0:
                cost[i, j] = d / 0.02 + a
    rows, cols = linear_sum_assignment(cost)
    taken = set()
    for i, j in zip(rows, cols):
        if cost[i, j] < 1e6:
            _follow(tracks[i], beliefs[j])
            taken.add(j)
    # A dropped object may bounce or be flung off the way it was carried: one that is still
    # not found is the object that looks like it, if exactly one unclaimed object does (as a
    # person looks around the table for the green marker they dropped).
    for track in tracks:
        if track.belief is None and track.carried_xy is not None:
            alike = [j for j, b in enumerate(beliefs) if j not in taken and not b.merged
                     and _appearance_cost(track.appearance, _appearance(b)) <= 4.0]
            if len(alike) == 1:
                _follow(track, beliefs[alike[0]])
                taken.add(alike[0])


def _follow(track: Track, belief: Belief) -> None:
    """The track's object is `belief`: it is expected where that is seen."""
    track.belief = belief
    track.expected_xy = np.asarray(belief.values["location"], dtype=np.float64).copy()
    track.carried_xy = None
