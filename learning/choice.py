"""One model choice per percept and role, by one stated criterion (see docs/learner.md).

For a percept p_j and a role (criterion: the start values of B_delta; expectation: the end
values of the percepts that changed), the candidates are

- every grounded concept of p_j in the library (a fixed region),
- the percept's general concept, "any" (the region of every value observed, grown to hold
  the task's values: the universe),
- the extension of each grounded concept that does not hold all the values (the concept
  grown, in its own PCA frame, to hold them: `PerceptModel.extended`),
- a new continuous model of the values (the paper's fallback, `PerceptModel.fit`).

Each is scored by how well it predicts the values under strong sampling (the size
principle): a value drawn from region h has density (1 - rho) / |h| inside it, and with
the outlier share rho it may be drawn from the whole universe instead (density 1: sizes are
measured as shares of what was seen, so "any" has |h| = 1). A fixed region scores
sum_k log p(x_k | h). A model fitted to the values would score them too well, so the
fitted candidates are scored prequentially: each value is predicted from the model fitted
to the values before it (the first from the universe), and since that depends on the
order, the score is averaged over orderings (all of them for n <= 4, else `orderings`
seeded ones), taken of the values in a canonical (sorted) order: the score, and so the
choice, does not depend on the order of the demonstrations.

|h| is the share of what the robot has seen of the percept that the region holds: the
library's observed values (every object of the scenes its tasks were taught in, thinned to
`REFERENCE_POINTS`) and the task's values. That is the region's informativeness made
into its size: "marker or tea bag or book" holds 89 % of the objects seen and gains little
by holding a task's values, however narrow its box. It needs no volume, so the
16-dimensional hue histogram is measured as the width is, by the objects it holds, and no
axis counts along which the objects seen do not differ.

For an expectation the learner also charges each candidate log(rho) for every start value
it holds (a teacher moves an object that does not satisfy the task yet), see
`GoalLearner._choose`.

The alternative criterion "occam" scores a fitted model on the values at its fit, times
an Occam factor: |h| for each of the two numbers fitted (centre and width, each known to
about the box's size), so |h|^2 for a new model, and |h|^(g/m) for an extension that grew
g of its 2m sides. It was measured against "prequential" on the generalisation suite
(docs/learner.md) and is kept for that comparison.

`GoalLearner(choice_sets=True)` sizes a place criterion by `ChoiceSets` instead: in each
demonstration, the share of the objects the teacher could have chosen (those the goal's
other criteria accept and its expectations do not yet hold) that the region holds. Where an
object lay is then evidence for a place only as far as it set the object apart from those
others (docs/learner.md, "Sizing the start place by the teacher's choices").
"""

import dataclasses
import itertools
import math
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from learning.model import FRAME, PCA, PerceptModel

FloatArray = npt.NDArray[np.float64]

PREQUENTIAL = "prequential"
OCCAM = "occam"
CRITERIA = (PREQUENTIAL, OCCAM)
# Candidate kinds, in the order a tie is broken in when their sizes are equal too.
CONCEPT, EXTENSION, NEW, GENERAL = "concept", "extension", "new", "general"
KINDS = (CONCEPT, EXTENSION, NEW, GENERAL)
# Orderings averaged exactly below this many values (4! = 24), sampled above.
_EXACT_UP_TO = 4
# The library's observed values a universe keeps (enough for a share to 0.3 %).
REFERENCE_POINTS = 300


def log_share(count: npt.ArrayLike, total: npt.ArrayLike) -> FloatArray:
    """log(count / total), a region that holds none of the values given half of one: its
    share is small, not zero."""
    return np.log(np.maximum(count, 0.5) / total)


@dataclasses.dataclass(frozen=True)
class Universe:
    """What the robot has seen of a percept: the library's observed values and the task's,
    the measure of every candidate's size.

    Attributes:
        points: (N, m) the observed values (the library's reference, thinned to at most
            `REFERENCE_POINTS`, and the task's values).
    """

    points: FloatArray

    @classmethod
    def of(cls, reference: FloatArray | None, X: FloatArray) -> "Universe":
        """The universe of the library's observed values and the task's values X."""
        if reference is None or len(reference) == 0:
            return cls(np.asarray(X, dtype=np.float64))
        if len(reference) > REFERENCE_POINTS:
            # Deterministic thinning that keeps old and new values alike.
            reference = reference[np.linspace(0, len(reference) - 1, REFERENCE_POINTS).round().astype(int)]
        return cls(np.vstack([reference, X]))

    def _log_count(self, inside: npt.NDArray[np.bool_]) -> FloatArray:
        return log_share(inside.sum(axis=-1), len(self.points))

    def model_log_share(self, model: PerceptModel, which: npt.NDArray[np.int_] | None = None) -> float:
        """log |h| of a model's region: the log share of the observed values it holds
        (`which`, the values it predicts, is one universe for all of them)."""
        return float(self._log_count(model.membership(self.points).astype(bool)))

    def boxes_log_share(self, mean: FloatArray, components: FloatArray, tau: FloatArray,
                        which: npt.NDArray[np.int_] | None = None) -> FloatArray:
        """log |h| of boxes centred at `mean` (..., m), axes `components` (..., m, m) as
        rows, half-widths `tau` (..., m)."""
        # v' = (v - mu) . e_i, as v . e_i - mu . e_i: one batched product (BLAS).
        proj = np.matmul(self.points, np.swapaxes(components, -1, -2))  # (..., N, m)
        offset = np.matmul(components, mean[..., :, None])[..., None, :, 0]  # (..., 1, m)
        return self._log_count(np.all(np.abs(proj - offset) < tau[..., None, :], axis=-1))

    def growing_log_share(self, model: PerceptModel, lo: FloatArray, hi: FloatArray,
                          which: npt.NDArray[np.int_] | None = None) -> FloatArray:
        """`frame_log_share` of boxes (p, n, m) that grow along axis 1 (lo never rises, hi
        never falls): a value once inside stays inside, so each value's first box is
        found by bisection instead of testing every box."""
        P = (self.points - model.mean_) @ model.components_.T  # (N, m)
        p, n, m = lo.shape
        first = np.zeros((p, len(P)), dtype=int)
        for a in range(p):
            for i in range(m):
                # lo_k < v' from k = #(lo_k >= v') on; v' < hi_k from k = #(hi_k <= v') on.
                below = np.searchsorted(-lo[a, :, i], -P[:, i], side="right")
                above = np.searchsorted(hi[a, :, i], P[:, i], side="right")
                np.maximum(first[a], np.maximum(below, above), out=first[a])
        counts = np.stack([np.cumsum(np.bincount(f, minlength=n + 1))[:n] for f in first])
        return log_share(counts, len(self.points))

    def frame_log_share(self, model: PerceptModel, lo: FloatArray, hi: FloatArray) -> FloatArray:
        """log |h| of boxes lo < v' < hi (..., m) in `model`'s own PCA frame."""
        P = (self.points - model.mean_) @ model.components_.T  # (N, m)
        inside = np.all((P > lo[..., None, :]) & (P < hi[..., None, :]), axis=-1)
        return self._log_count(inside)


@dataclasses.dataclass(frozen=True)
class ChoiceSets:
    """The objects each demonstration's teacher chose among, the measure of a place
    criterion's size: in demonstration k, |h|_k = #(its choices inside h) / #(its choices).

    The shares are per value, so every method takes `which`: the index of the
    demonstration whose choices measure each box (default: one box per demonstration, in
    order).

    Attributes:
        points: (n, S, m) the choices' values, demonstration by demonstration, padded.
        valid: (n, S) which of `points` are choices (at least one a demonstration: the
            object moved).
    """

    points: FloatArray
    valid: npt.NDArray[np.bool_]

    def __post_init__(self) -> None:
        if self.points.ndim != 3 or self.valid.shape != self.points.shape[:2] or not self.valid.any(axis=1).all():
            raise ValueError("choice sets need (n, S, m) points and an (n, S) mask with a choice in every row")

    @classmethod
    def of(cls, choices: Sequence[FloatArray]) -> "ChoiceSets":
        """Choice sets from each demonstration's (S_k, m) values."""
        width = max(len(c) for c in choices)
        dim = choices[0].shape[1]
        points = np.zeros((len(choices), width, dim))
        valid = np.zeros((len(choices), width), dtype=bool)
        for k, c in enumerate(choices):
            points[k, :len(c)] = c
            valid[k, :len(c)] = True
        return cls(points, valid)

    def __len__(self) -> int:
        return len(self.points)

    def take(self, order: npt.NDArray[np.int_]) -> "ChoiceSets":
        """The choice sets reordered as the values are."""
        return ChoiceSets(self.points[order], self.valid[order])

    def _log_count(self, inside: npt.NDArray[np.bool_], which: npt.NDArray[np.int_]) -> FloatArray:
        valid = self.valid[which]
        return log_share((inside & valid).sum(axis=-1), valid.sum(axis=-1))

    def _which(self, which: npt.NDArray[np.int_] | None) -> npt.NDArray[np.int_]:
        return np.arange(len(self)) if which is None else np.asarray(which, dtype=int)

    def model_log_share(self, model: PerceptModel, which: npt.NDArray[np.int_] | None = None) -> FloatArray:
        """log |h|_k of a model's region in each demonstration `which` (default: all)."""
        w = self._which(which)
        pts = self.points[w]
        inside = model.membership(pts.reshape(-1, pts.shape[-1])).astype(bool).reshape(pts.shape[:-1])
        return self._log_count(inside, w)

    def boxes_log_share(self, mean: FloatArray, components: FloatArray, tau: FloatArray,
                        which: npt.NDArray[np.int_] | None = None) -> FloatArray:
        """log |h|_k of boxes (..., m) as `Universe.boxes_log_share`, box j measured by
        the choices of demonstration which[j]."""
        w = self._which(which)
        pts = self.points[w]  # (..., S, m)
        proj = np.einsum("...sm,...im->...si", pts, components)
        offset = np.einsum("...im,...m->...i", components, mean)[..., None, :]
        return self._log_count(np.all(np.abs(proj - offset) < tau[..., None, :], axis=-1), w)

    def growing_log_share(self, model: PerceptModel, lo: FloatArray, hi: FloatArray,
                          which: npt.NDArray[np.int_] | None = None) -> FloatArray:
        """log |h|_k of boxes lo < v' < hi (..., m) in `model`'s own PCA frame."""
        w = self._which(which)
        P = (self.points[w] - model.mean_) @ model.components_.T  # (..., S, m)
        inside = np.all((P > lo[..., None, :]) & (P < hi[..., None, :]), axis=-1)
        return self._log_count(inside, w)


def canonical_order(X: FloatArray) -> npt.NDArray[np.int_]:
    """The permutation that puts the rows of X in lexicographic order."""
    return np.lexsort(X.T[::-1]) if len(X) > 1 else np.arange(len(X))


def canonical(X: FloatArray) -> FloatArray:
    """The rows of X in lexicographic order: a function of the set of values only."""
    return X[canonical_order(X)]


def orderings(n: int, *, count: int, seed: int) -> npt.NDArray[np.int_]:
    """The orderings a prequential score averages over: all n! for small n, else `count`
    drawn from `seed` (shape (k, n))."""
    if n <= _EXACT_UP_TO:
        return np.array(list(itertools.permutations(range(n))), dtype=int).reshape(-1, n)
    rng = np.random.default_rng([seed, n])
    return np.array([rng.permutation(n) for _ in range(count)], dtype=int)


def log_density(inside: npt.ArrayLike, log_share: npt.ArrayLike, outlier_share: float) -> FloatArray:
    """log p(x | h) = log((1 - rho) [x in h] / |h| + rho), elementwise."""
    inside = np.asarray(inside, dtype=bool)
    log_share = np.asarray(log_share, dtype=np.float64)
    hit = np.logaddexp(math.log1p(-outlier_share) - log_share, math.log(outlier_share))
    return np.where(inside, hit, math.log(outlier_share))


def fixed_score(model: PerceptModel, X: FloatArray, universe: "Universe | ChoiceSets", outlier_share: float) -> float:
    """sum_k log p(x_k | h) of a region that was not fitted to X."""
    return float(np.sum(log_density(model.membership(X).astype(bool), universe.model_log_share(model), outlier_share)))


def new_model_score(
    X: FloatArray,
    universe: "Universe | ChoiceSets",
    *,
    c: float,
    sigma_floor: float,
    outlier_share: float,
    criterion: str,
    count: int,
    seed: int,
    share_floor: float | FloatArray = -math.inf,
    axes: str = PCA,
) -> float:
    """The score of a new continuous model of X (X in canonical order): each value
    predicted from the model of the values before it, the first by the universe (log 0);
    `axes` the models' (`PerceptModel`).

    A predicting region counts as holding at least exp(share_floor) of what was seen (a
    log share, or one per value of X for choice sets): a region fitted to a few values that
    lie close together is no evidence of a concept more specific than any the robot knows
    of the percept (docs/learner.md, "How specific a new concept can be")."""
    n = len(X)
    if criterion == OCCAM:
        _check_one_universe(universe)
        model = PerceptModel(c=c, sigma_floor=sigma_floor, axes=axes).fit(X)
        share = np.maximum(universe.model_log_share(model), share_floor)
        fit = float(np.sum(log_density(model.membership(X).astype(bool), share, outlier_share)))
        # Two numbers fitted per axis (centre and width), each known to about the box's width.
        return float(fit + 2.0 * share)
    if n == 1:
        return 0.0
    perms = orderings(n, count=count, seed=seed)
    Xp = X[perms]  # (p, n, m)
    mean, vectors, tau = prefix_boxes(Xp, c=c, sigma_floor=sigma_floor, axes=axes)
    nxt = Xp[:, 1:]
    proj = np.einsum("pkm,pkmi->pki", nxt - mean, vectors)
    inside = np.all(np.abs(proj) < tau, axis=-1)
    floor = np.asarray(share_floor, dtype=np.float64)
    if floor.ndim:
        floor = floor[perms[:, 1:]]
    share = np.maximum(universe.boxes_log_share(mean, np.swapaxes(vectors, -1, -2), tau, which=perms[:, 1:]), floor)
    return float(np.mean(np.sum(log_density(inside, share, outlier_share), axis=1)))


def prefix_boxes(Xp: FloatArray, *, c: float, sigma_floor: float,
                 axes: str = PCA) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The new models of the first 1 .. n-1 values of each ordering Xp (p, n, m): their
    means (p, n-1, m), axes (p, n-1, m, m; columns) and half-widths tau (p, n-1, m); the
    principal axes, or with `axes="frame"` the values' own."""
    n = Xp.shape[1]
    k = np.arange(1, n)[None, :, None]
    S1 = np.cumsum(Xp, axis=1)[:, :-1]  # sums of the first 1..n-1 values
    S2 = np.cumsum(Xp[..., :, None] * Xp[..., None, :], axis=1)[:, :-1]
    mean = S1 / k
    cov = S2 / k[..., None] - mean[..., :, None] * mean[..., None, :]
    if axes == FRAME:
        eigenvalues = np.diagonal(cov, axis1=-2, axis2=-1)
        vectors = np.broadcast_to(np.eye(Xp.shape[-1]), cov.shape)
    else:
        eigenvalues, vectors = np.linalg.eigh(cov)  # vectors: columns are the axes
    tau = c * np.maximum(np.sqrt(np.clip(eigenvalues, 0.0, None)), sigma_floor)
    return mean, vectors, tau


def grown_bounds(model: PerceptModel, Pp: FloatArray, pad: float) -> tuple[FloatArray, FloatArray]:
    """The box before each value of the orderings Pp (p, n, m, in the concept's own frame):
    the concept's, grown to hold the values before it (each padded), as lo < v' < hi."""
    start = np.broadcast_to(model.tau_, Pp[:, :1].shape)
    lo = np.minimum.accumulate(np.concatenate([-start, Pp[:, :-1] - pad], axis=1), axis=1)
    hi = np.maximum.accumulate(np.concatenate([start, Pp[:, :-1] + pad], axis=1), axis=1)
    return np.minimum(lo, -model.tau_), np.maximum(hi, model.tau_)


def extension_score(
    model: PerceptModel,
    X: FloatArray,
    universe: "Universe | ChoiceSets",
    *,
    pad: float,
    outlier_share: float,
    criterion: str,
    count: int,
    seed: int,
) -> float:
    """The score of `model` extended to hold X (X in canonical order)."""
    n, _ = X.shape
    P = (X - model.mean_) @ model.components_.T  # (n, m) in the concept's frame
    if criterion == OCCAM:
        _check_one_universe(universe)
        lo = np.minimum(-model.tau_, P.min(axis=0) - pad)
        hi = np.maximum(model.tau_, P.max(axis=0) + pad)
        share = float(universe.frame_log_share(model, lo, hi))
        # Of the box's 2m numbers (a bound per side), those the values moved were fitted.
        grown = int(np.sum(lo < -model.tau_) + np.sum(hi > model.tau_))
        fit = float(np.sum(log_density(np.ones(n, dtype=bool), share, outlier_share)))
        return fit + grown / len(model.tau_) * share
    perms = orderings(n, count=count, seed=seed)
    Pp = P[perms]  # (p, n, m)
    lo, hi = grown_bounds(model, Pp, pad)
    inside = np.all((Pp > lo) & (Pp < hi), axis=-1)
    share = universe.growing_log_share(model, lo, hi, which=perms)
    return float(np.mean(np.sum(log_density(inside, share, outlier_share), axis=1)))


def _check_one_universe(universe: "Universe | ChoiceSets") -> None:
    """The Occam criterion sizes a region once, on one universe: choice sets give each value
    its own, which only prequential scoring uses."""
    if not isinstance(universe, Universe):
        raise TypeError(f"criterion {OCCAM!r} sizes a region on one Universe, got {type(universe).__name__}; "
                        f"choice sets are scored with criterion {PREQUENTIAL!r}")


def logsumexp(x: npt.ArrayLike) -> float:
    """log sum exp(x), -inf for none finite."""
    # numpy's own: scipy.special.logsumexp costs ~100 us a call in array-API dispatch, which
    # dominated learning curves.
    x = np.asarray(x, dtype=np.float64)
    top = float(np.max(x))
    return top + float(np.log(np.sum(np.exp(x - top)))) if np.isfinite(top) else top


def softmax(scores: Sequence[float]) -> FloatArray:
    """Normalised posterior weights of log scores."""
    s = np.asarray(scores, dtype=np.float64)
    top = np.max(s)
    w = np.exp(s - top)
    return w / w.sum()
