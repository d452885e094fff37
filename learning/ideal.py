"""An ideal observer: what n demonstrations tell at all (docs/learner.md, "What n
demonstrations tell").

A yardstick for the learner, not a learner the robot could use: it is told each object's
kind and colour exactly (perception gives the robot neither), where the task's objects must
end (it is never wrong about hE), and that the task is one of a small family of
conjunctions,

    kind (one kind, or any) x colour (one colour, or any) x source place (anywhere, on the
    shelf, on the table, the left side of the table, the right side of the table)

Each demonstration is its start scene, the objects in it as symbols (kind, colour, place),
and the object moved. The observer takes the hypothesis of greatest posterior, under one of
two likelihoods:

- "size": the size principle as the learner has it (docs/learner.md): the moved object is
  drawn from h, p = (1 - rho) [x in h] / |h| + rho, |h| the share of the objects seen that
  h holds;
- "choice": the teacher's choice: the teacher took one of the objects of the scene that h
  holds and that are not yet where the task puts them, each alike,
  p = (1 - rho) [x in h] / #choices(h) + rho / #(objects not yet done).

and a prior that adds `any_bonus` nats for each of kind and colour that is "any": 0 is
flat, a positive bonus says most tasks do not care about a feature, a negative one that
most do. Ties go to the broader hypothesis (more "any", then the larger place). What it
reaches at each n bounds what a learner of this family can reach from those
demonstrations, with that prior; across priors, it shows what a prior trades between tasks
that restrict a feature and tasks that do not.
"""

import dataclasses
import itertools
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

ANY = "any"
SHELF, TABLE_LEFT, TABLE_RIGHT = "shelf", "table_left", "table_right"
# Each source place, as the set of symbolic places it holds; listed broadest first.
PLACES: dict[str, frozenset[str]] = {
    "anywhere": frozenset({SHELF, TABLE_LEFT, TABLE_RIGHT}),
    "table": frozenset({TABLE_LEFT, TABLE_RIGHT}),
    "shelf": frozenset({SHELF}),
    "table_left": frozenset({TABLE_LEFT}),
    "table_right": frozenset({TABLE_RIGHT}),
}
SIZE, CHOICE = "size", "choice"
LIKELIHOODS = (SIZE, CHOICE)


@dataclasses.dataclass(frozen=True)
class SymbolicObject:
    """An object as the ideal observer knows it: kind, colour, place ("shelf",
    "table_left", "table_right"; anything else lies in no source place), and whether it is
    already where the task puts it."""

    kind: str
    colour: str
    place: str
    done: bool = False


@dataclasses.dataclass(frozen=True)
class SymbolicDemonstration:
    """A demonstration's start scene and the index of the object the teacher moved."""

    scene: tuple[SymbolicObject, ...]
    moved: int

    def __post_init__(self) -> None:
        if not 0 <= self.moved < len(self.scene):
            raise ValueError(f"moved={self.moved} is not an object of the scene's {len(self.scene)}")
        if self.scene[self.moved].done:
            raise ValueError("the moved object was already done: a teacher moves an object the task still needs")


@dataclasses.dataclass(frozen=True)
class Hypothesis:
    """kind, colour ("any" or one) and source place (a key of `PLACES`)."""

    kind: str
    colour: str
    place: str

    def holds(self, obj: SymbolicObject) -> bool:
        return ((self.kind == ANY or obj.kind == self.kind) and (self.colour == ANY or obj.colour == self.colour)
                and obj.place in PLACES[self.place])

    @property
    def breadth(self) -> tuple[int, int]:
        """What a tie is broken by: the number of "any", then how many places it holds."""
        return (self.kind == ANY) + (self.colour == ANY), len(PLACES[self.place])


def hypotheses(kinds: Sequence[str], colours: Sequence[str]) -> list[Hypothesis]:
    """The family, in a fixed order: every kind or any x every colour or any x every place."""
    return [Hypothesis(k, c, p) for k, c, p in itertools.product(
        (ANY, *sorted(set(kinds))), (ANY, *sorted(set(colours))), PLACES)]


def holds_matrix(family: Sequence[Hypothesis], objects: Sequence[SymbolicObject]) -> npt.NDArray[np.bool_]:
    """(H, k): whether each hypothesis holds each object."""
    return np.array([[h.holds(o) for o in objects] for h in family], dtype=bool).reshape(len(family), len(objects))


class IdealObserver:
    """The most probable hypothesis of the family given demonstrations.

    Parameters:
        kinds, colours: the world's (the family's values besides "any").
        likelihood: "size" or "choice" (module docstring).
        any_bonus: nats of prior for each of kind and colour that is "any".
        outlier_share: rho.

    Attributes (after fit):
        family_: the hypotheses; log_posterior_: their unnormalised log posteriors;
        hypothesis_: the one chosen.
    """

    def __init__(self, kinds: Sequence[str], colours: Sequence[str], *, likelihood: str = SIZE,
                 any_bonus: float = 0.0, outlier_share: float = 0.01) -> None:
        self.kinds = tuple(kinds)
        self.colours = tuple(colours)
        self.likelihood = likelihood
        self.any_bonus = any_bonus
        self.outlier_share = outlier_share

    def _validate_params(self) -> None:
        if not self.kinds or not self.colours:
            raise ValueError(f"kinds={self.kinds!r} and colours={self.colours!r} must each name one or more")
        if self.likelihood not in LIKELIHOODS:
            raise ValueError(f"likelihood={self.likelihood!r} must be one of {LIKELIHOODS}")
        if not 0.0 < self.outlier_share < 1.0:
            raise ValueError(f"outlier_share={self.outlier_share!r} must lie in (0, 1)")
        if not np.isfinite(self.any_bonus):
            raise ValueError(f"any_bonus={self.any_bonus!r} must be a finite number of nats")

    def fit(self, demonstrations: Sequence[SymbolicDemonstration],
            seen: Sequence[SymbolicObject] | None = None) -> "IdealObserver":
        """Score every hypothesis on the demonstrations.

        Args:
            demonstrations: one or more.
            seen: the objects a region's size is the share of ("size"; default: every
                object of the demonstrations' scenes).
        """
        self._validate_params()
        if not demonstrations:
            raise ValueError("no demonstration to learn from")
        family = hypotheses(self.kinds, self.colours)
        rho = self.outlier_share
        scores = np.array([self.any_bonus * ((h.kind == ANY) + (h.colour == ANY)) for h in family])
        if self.likelihood == SIZE:
            universe = list(seen) if seen is not None else [o for d in demonstrations for o in d.scene]
            size = np.maximum(holds_matrix(family, universe).mean(axis=1), 0.5 / max(len(universe), 1))
        for demo in demonstrations:
            inside = holds_matrix(family, demo.scene)
            x_in = inside[:, demo.moved]
            if self.likelihood == SIZE:
                scores += np.log((1 - rho) * x_in / size + rho)
            else:
                open_ = ~np.array([o.done for o in demo.scene])
                choices = (inside & open_).sum(axis=1)
                scores += np.log((1 - rho) * x_in / np.maximum(choices, 1) + rho / open_.sum())
        self.family_ = family
        self.log_posterior_ = scores
        best = np.flatnonzero(scores >= scores.max() - 1e-9)
        self.hypothesis_ = family[max(best, key=lambda i: family[i].breadth)]
        return self

    def posterior(self) -> npt.NDArray[np.float64]:
        """The normalised posterior over `family_`."""
        p = np.exp(self.log_posterior_ - self.log_posterior_.max())
        return p / p.sum()

    def selects(self, objects: Sequence[SymbolicObject]) -> npt.NDArray[np.bool_]:
        """Whether the chosen hypothesis selects each object: holds it, and it is not done."""
        return np.array([self.hypothesis_.holds(o) and not o.done for o in objects], dtype=bool)
