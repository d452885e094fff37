"""One kind, one hypothesis: the percepts that a kind decides together, chosen as one
(docs/learner.md, "One kind, one hypothesis").

Width, height, corners and area are four percepts of one thing, the kind of object. Chosen
one by one, each counts the same objects as its own evidence, and a percept in which two
objects of different kinds happen to agree is read as a concept of its own: a marker and a
book are alike in height, so after one of each, T1's height concept ("book or marker")
explains both by the size principle, and hC rejects every tea bag and pill bottle though
no task was ever about height. The library's concepts of these percepts were grounded as
parts of one kind, a task's conjunction.

So in hC the group's hypotheses are whole kinds:

- "any": every percept of the group its general concept;
- a source's kind: the concepts one task grounded of the group's percepts, as one region
  (the objects all of them hold), the others "any";
- its extension: those concepts grown to hold the values (each that does not hold them);
- a new kind: a new model of every percept of the group.

Each is scored by the learner's criterion (`learning.choice`) on the objects as wholes: the
size |h| is the share of the objects seen that the whole region holds, a fixed region scores
sum_k log p(x_k | h), and a fitted one predicts each object from the region fitted to the
objects before it, averaged over orderings. A new kind counts as holding at least the
share of the smallest kind the library holds, as a new concept does per percept.
"""

import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence

import numpy as np
import numpy.typing as npt

from learning.choice import CONCEPT, EXTENSION, GENERAL, NEW, canonical_order, log_density, log_share, orderings
from learning.model import PerceptModel

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]

# The percepts a kind decides, chosen as one in hC when the percept set has them all.
DEFAULT_KIND_GROUPS: tuple[tuple[str, ...], ...] = (("width", "height", "corners", "area"),)


@dataclasses.dataclass(frozen=True)
class KindHypothesis:
    """One hypothesis of a kind group.

    Attributes:
        name: for people ("T1's kind", "T1's kind, extended", "a new kind", "any kind").
        kind: "concept" (a source's kind), "extension", "new" or "general".
        parts: percept -> the index of the candidate it takes in that percept's ranked list.
        log_score: its score on the objects as wholes.
        log_share: log |h| of the whole region.
    """

    name: str
    kind: str
    parts: Mapping[str, int]
    log_score: float
    log_share: float


@dataclasses.dataclass(frozen=True)
class _Grown:
    """A component's prequential boxes: inside (p, n) whether value k lies in the box
    before it, and universe (p, n, N) which seen values that box holds."""

    inside: BoolArray
    universe: BoolArray


def _fixed(model: PerceptModel, X: FloatArray, U: FloatArray, perms: npt.NDArray[np.int_]) -> _Grown:
    inside = model.membership(X).astype(bool)[perms]
    held = model.membership(U).astype(bool)
    return _Grown(inside, np.broadcast_to(held, inside.shape + held.shape))


def _extended(model: PerceptModel, X: FloatArray, U: FloatArray, perms: npt.NDArray[np.int_], pad: float) -> _Grown:
    """The concept's box, grown (in its own frame) to hold the values before each."""
    P = ((X - model.mean_) @ model.components_.T)[perms]  # (p, n, m)
    start = np.broadcast_to(model.tau_, P[:, :1].shape)
    lo = np.minimum(np.minimum.accumulate(np.concatenate([-start, P[:, :-1] - pad], axis=1), axis=1), -model.tau_)
    hi = np.maximum(np.maximum.accumulate(np.concatenate([start, P[:, :-1] + pad], axis=1), axis=1), model.tau_)
    inside = np.all((P > lo) & (P < hi), axis=-1)
    Q = (U - model.mean_) @ model.components_.T  # (N, m)
    held = np.all((Q[None, None] > lo[:, :, None]) & (Q[None, None] < hi[:, :, None]), axis=-1)
    return _Grown(inside, held)


def _new(X: FloatArray, U: FloatArray, perms: npt.NDArray[np.int_], c: float, sigma_floor: float) -> _Grown:
    """New models fitted to the values before each (the first predicted by the universe)."""
    Xp = X[perms]  # (p, n, m)
    p, n, m = Xp.shape
    k = np.arange(1, n)[None, :, None]
    S1 = np.cumsum(Xp, axis=1)[:, :-1]
    S2 = np.cumsum(Xp[..., :, None] * Xp[..., None, :], axis=1)[:, :-1]
    mean = S1 / k
    cov = S2 / k[..., None] - mean[..., :, None] * mean[..., None, :]
    eigenvalues, vectors = np.linalg.eigh(cov)
    tau = c * np.maximum(np.sqrt(np.clip(eigenvalues, 0.0, None)), sigma_floor)
    proj = np.einsum("pkm,pkmi->pki", Xp[:, 1:] - mean, vectors)
    inside = np.ones((p, n), dtype=bool)
    inside[:, 1:] = np.all(np.abs(proj) < tau, axis=-1)
    held = np.ones((p, n, len(U)), dtype=bool)
    projU = np.einsum("um,pkmi->pkui", U, vectors) - np.einsum("pkm,pkmi->pki", mean, vectors)[:, :, None, :]
    held[:, 1:] = np.all(np.abs(projU) < tau[:, :, None, :], axis=-1)
    return _Grown(inside, held)


def _score(parts: Sequence[_Grown], rho: float, floor: float = -math.inf, skip_first: bool = False) -> tuple[float, float]:
    """The mean over orderings of sum_k log p(x_k | h_(k-1)) of the parts' conjunction, and
    log |h| of the last region (of the first ordering)."""
    inside = np.logical_and.reduce([g.inside for g in parts])
    held = np.logical_and.reduce([g.universe for g in parts])
    share = np.maximum(log_share(held.sum(axis=-1), held.shape[-1]), floor)
    dens = log_density(inside, share, rho)
    if skip_first:
        dens = dens[:, 1:]
    return float(np.mean(np.sum(dens, axis=1))), float(share[0, -1])


def kind_hypotheses(
    rows: Mapping[str, Sequence[tuple[object, PerceptModel]]],
    X: Mapping[str, FloatArray],
    U: Mapping[str, FloatArray],
    sources: Mapping[str, Mapping[str, int]],
    *,
    pads: Mapping[str, float],
    new_model: Callable[[str, FloatArray], PerceptModel],
    c: float,
    sigma_floors: Mapping[str, float],
    outlier_share: float,
    count: int,
    seed: int,
    given: Mapping[str, FloatArray] | None = None,
    answer_noise: float | None = None,
) -> list[KindHypothesis]:
    """Every hypothesis of a kind group, scored.

    Args:
        rows: percept -> its ranked candidates (CandidateScore, model), as `GoalLearner._choose`
            made them; each has one GENERAL row and, for a concept that does not hold the
            values, an EXTENSION row (`extends` its id).
        X: percept -> (n, m) the values, the rows of every percept the same objects.
        U: percept -> (N, m) what was seen, aligned the same way.
        sources: a source's name -> percept -> the index of its CONCEPT row.
        pads, new_model, c, sigma_floors: how each percept's regions grow and are fitted.
        outlier_share, count, seed: rho and the orderings (`learning.choice.orderings`).
        given: percept -> (q, m) answered examples besides X (aligned), which fitted
            hypotheses are grown to hold, each one it had to grow for costing
            log(epsilon) - log(1 - epsilon).
    """
    members = list(rows)
    n = len(next(iter(X.values())))
    order = canonical_order(np.hstack([X[p] for p in members]))
    X = {p: np.asarray(X[p], dtype=np.float64)[order] for p in members}
    perms = orderings(n, count=count, seed=seed)
    rho = outlier_share
    Y = {p: np.asarray(given[p], dtype=np.float64).reshape(len(given[p]), -1) for p in members} if given else None
    q = 0 if Y is None else len(next(iter(Y.values())))
    examples = {p: X[p] if not q else np.vstack([X[p], Y[p]]) for p in members}
    eps_a = rho if answer_noise is None else answer_noise
    surprise = math.log(eps_a) - math.log1p(-eps_a)

    def index(p: str, kind: str, extends: str | None = None) -> int:
        return next(i for i, (s, _) in enumerate(rows[p]) if s.kind == kind and (extends is None or s.extends == extends))

    def answers_cost(region: Callable[[str, FloatArray], PerceptModel]) -> float:
        # Each answer predicted by the whole region grown to the objects and answers before it.
        missed = 0
        for j in range(q):
            held = all(region(p, np.vstack([X[p], Y[p][:j]])).membership(Y[p][j:j + 1])[0] for p in members)
            missed += not held
        return surprise * missed

    general = {p: index(p, GENERAL) for p in members}
    fixed_general = {p: _fixed(rows[p][general[p]][1], X[p], U[p], perms) for p in members}
    out = []
    score, share = _score(list(fixed_general.values()), rho)
    out.append(KindHypothesis("any kind", GENERAL, dict(general), score, share))
    source_shares = []
    for name, concepts in sources.items():
        parts = {p: concepts.get(p, general[p]) for p in members}
        grown = {p: _fixed(rows[p][k][1], X[p], U[p], perms) if p in concepts else fixed_general[p]
                 for p, k in parts.items()}
        score, share = _score(list(grown.values()), rho)
        out.append(KindHypothesis(f"{name}'s kind", CONCEPT, parts, score, share))
        source_shares.append(share)
        short = [p for p in concepts if not rows[p][concepts[p]][1].membership(examples[p]).all()]
        if not short:
            continue
        ext_parts = {**parts, **{p: index(p, EXTENSION, rows[p][concepts[p]][0].concept_id) for p in short}}
        for p in short:
            grown[p] = _extended(rows[p][concepts[p]][1], X[p], U[p], perms, pads[p])
        score, share = _score(list(grown.values()), rho)
        score += answers_cost(lambda p, V: rows[p][concepts[p]][1].extended(V, pad=pads[p]) if p in short
                              else rows[p][parts[p]][1])
        out.append(KindHypothesis(f"{name}'s kind, extended", EXTENSION, ext_parts, score, share))
    if n > 1:
        floor = min(source_shares) if source_shares else -math.inf
        fitted = [_new(X[p], U[p], perms, c, sigma_floors[p]) for p in members]
        score, _ = _score(fitted, rho, floor, skip_first=True)
    else:
        score = 0.0
    new_parts = {p: index(p, NEW) for p in members}
    news = {p: rows[p][new_parts[p]][1] for p in members}
    held = np.logical_and.reduce([news[p].membership(U[p]).astype(bool) for p in members])
    score += answers_cost(new_model)
    out.append(KindHypothesis("a new kind", NEW, new_parts, score, float(log_share(held.sum(), len(held)))))
    return out
