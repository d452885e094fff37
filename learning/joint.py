"""hC as one hypothesis: the criteria chosen together, on whole objects (docs/learner.md, "One
kind, one hypothesis; hC as one hypothesis").

Chosen percept by percept, each criterion is sized by the share of everything seen that it
holds, as if the percepts were independent. They are not: a kind decides width, height,
corners and area alike (`learning.kinds`), and a colour is rarer among some kinds than
among all objects. After two green tea bags, "green" holds 30 % of the objects seen, but
half of the tea bags: the evidence that the colour matters, given that the kind does, is a
factor of two per tea bag, not of three.

So hC's hypotheses are conjunctions of one hypothesis per group (a kind; a place, in one of
its frames; each other percept on its own), and each is scored as one region under strong
sampling: an object moved is drawn from the objects the whole conjunction holds, |h| the
share of the objects seen that it holds, p = (1 - rho) [x in h] / |h| + rho; regions
fitted to the objects predict each from the objects before it (averaged over orderings),
and a new model counts as holding at least what the group's most specific library region
would, in the same conjunction. Each group keeps its best hypotheses scored on their own
(`KEEP`, and "any") for the joint; each percept takes its marginal over the joint.
"""

import itertools
from collections.abc import Mapping, Sequence

import numpy as np
import numpy.typing as npt

from learning.choice import CONCEPT, EXTENSION, GENERAL, NEW, log_density, log_share, logsumexp
from learning.kinds import GroupHypothesis, extended, fixed, new
from learning.model import PCA, PerceptModel

FloatArray = npt.NDArray[np.float64]
# The hypotheses of each group, ranked on their own, that the joint is taken over (and the
# group's "any").
KEEP = 4


def percept_group(
    p: str,
    rows: Sequence[tuple[object, PerceptModel]],
    X: FloatArray,
    U: FloatArray,
    perms: npt.NDArray[np.int_],
    *,
    pad: float,
    c: float,
    sigma_floor: float,
    others: Mapping[str, int] | None = None,
    axes: str = PCA,
) -> list[GroupHypothesis]:
    """One percept's candidates as hypotheses (of its own, or of a frame group: `others`,
    the other frames' GENERAL rows, which each of these leaves "any"); `axes`, its new
    models' (`PerceptModel`)."""
    concepts = {s.concept_id: model for s, model in rows if s.kind == CONCEPT}
    floor = None
    if concepts:
        smallest = min(concepts.values(), key=lambda m: float(np.mean(m.membership(U))))
        floor = (fixed(smallest, X, U, perms),)
    out = []
    for k, (s, model) in enumerate(rows):
        parts = {**(others or {}), p: k}
        if s.kind in (CONCEPT, GENERAL):
            out.append(GroupHypothesis(s.name, s.kind, parts, (fixed(model, X, U, perms),)))
        elif s.kind == EXTENSION:
            out.append(GroupHypothesis(s.name, s.kind, parts, (extended(concepts[s.extends], X, U, perms, pad),)))
        elif s.kind == NEW:
            out.append(GroupHypothesis(s.name, s.kind, parts, (new(X, U, perms, c, sigma_floor, axes),), floor=floor))
    return out


def _conjunction(h: GroupHypothesis) -> tuple[npt.NDArray[np.bool_], npt.NDArray[np.bool_]]:
    """A hypothesis's own region, its parts ANDed: (inside (p, n), held (p, n, N))."""
    inside = h.grown[0].inside
    held = h.grown[0].universe
    for g in h.grown[1:]:
        inside, held = inside & g.inside, held & g.universe
    return inside, held


def score(hypotheses: Sequence[GroupHypothesis], rho: float, cache: dict | None = None) -> float:
    """The mean over orderings of sum_k log p(x_k | h_(k-1)) of the hypotheses' conjunction,
    plus what their answers cost and their log priors."""
    cache = {} if cache is None else cache
    own = []
    for h in hypotheses:
        if id(h) not in cache:
            cache[id(h)] = _conjunction(h)
        own.append(cache[id(h)])
    inside, held = own[0]
    for i, b in own[1:]:
        inside, held = inside & i, held & b
    N = held.shape[-1]
    share = log_share(held.sum(axis=-1), N)
    for j, h in enumerate(hypotheses):
        if h.floor is None:
            continue
        # The same conjunction with the group's most specific library region in place of the model.
        bound = h.floor[0].universe
        for g in h.floor[1:]:
            bound = bound & g.universe
        for i, (_, b) in enumerate(own):
            if i != j:
                bound = bound & b
        share = np.maximum(share, log_share(bound.sum(axis=-1), N))
    total = float(np.mean(np.sum(log_density(inside, share, rho), axis=1)))
    return total + sum(h.answers + h.log_prior for h in hypotheses)


def joint_marginals(
    groups: Sequence[Sequence[GroupHypothesis]], rows: Mapping[str, int], rho: float, *, keep: int = KEEP,
) -> tuple[dict[str, dict[int, float]], dict[str, dict[int, float]], list[tuple[tuple[GroupHypothesis, ...], float]]]:
    """Every percept's candidates' log weights over hC's joint hypotheses.

    Args:
        groups: each group's hypotheses; together they cover every percept of hC once.
        rows: percept -> how many candidates it has (a candidate no joint takes weighs
            `NO_WEIGHT`).
        keep: of each group, the best this many on their own, and its "any".

    Returns:
        percept -> candidate index -> the log of its marginal weight (the sum over the joint
        hypotheses that take it), and -> the log weight of the best of them (its
        max-marginal: the most probable joint takes the candidate of largest max-marginal
        in every percept, where several joints that differ only in a region no object
        tells apart, a concept and its unearned extension, do not add up against it); and
        the joint hypotheses scored.
    """
    kept = []
    cache: dict = {}
    for group in groups:
        alone = sorted(range(len(group)), key=lambda i: (-round(score([group[i]], rho, cache), 9), i))
        chosen = alone[:keep] + [i for i in alone[keep:] if group[i].kind == GENERAL]
        kept.append([group[i] for i in sorted(chosen)])
    joints = [(combo, score(combo, rho, cache)) for combo in itertools.product(*kept)]
    logs = np.array([s for _, s in joints])
    summed: dict[str, dict[int, float]] = {}
    best: dict[str, dict[int, float]] = {}
    for p, count in rows.items():
        summed[p], best[p] = {}, {}
        for k in range(count):
            mine = logs[[any(h.parts.get(p) == k for h in combo) for combo, _ in joints]]
            summed[p][k] = logsumexp(mine) if len(mine) else NO_WEIGHT
            best[p][k] = float(np.max(mine)) if len(mine) else NO_WEIGHT
    return summed, best, joints


# The log weight of a candidate that no joint hypothesis takes: none.
NO_WEIGHT = -1e4
