"""One kind, one hypothesis: the percepts that a kind decides together, chosen as one
(docs/learner.md, "One kind, one hypothesis; hC as one hypothesis").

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

They are scored with hC's other groups (the place, the colour) as one hypothesis
(`learning.joint`), by the learner's criterion (`learning.choice`) on the objects as wholes:
the size |h| is the share of the objects seen that the whole region holds, a fixed region
scores sum_k log p(x_k | h), and a fitted one predicts each object from the region fitted to
the objects before it, averaged over orderings. A new kind counts as holding at least what
the smallest kind the library holds would, as a new concept does per percept. This module
makes each hypothesis's regions (`Grown`, box by box as the objects come).
"""

import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence

import numpy as np
import numpy.typing as npt

from learning.choice import CONCEPT, EXTENSION, GENERAL, NEW, grown_bounds, prefix_boxes
from learning.model import PCA, PerceptModel

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]

# The percepts a kind decides, chosen as one in hC when the percept set has them all.
DEFAULT_KIND_GROUPS: tuple[tuple[str, ...], ...] = (("width", "height", "corners", "area"),)


@dataclasses.dataclass(frozen=True)
class Grown:
    """A region's prequential boxes on the objects in one ordering set: inside (p, n),
    whether object k lies in the box before it (the box fitted to the objects before it, or
    a fixed region), and universe (p, n, N), which objects seen that box holds."""

    inside: BoolArray
    universe: BoolArray


@dataclasses.dataclass(frozen=True)
class GroupHypothesis:
    """One hypothesis of a group of percepts chosen as one (a kind, a place, a percept on
    its own), as a factor of hC's joint hypothesis (`learning.joint`).

    Attributes:
        name: for people ("T1's kind", "a new kind", "any kind", "green", ...).
        kind: "concept", "extension", "new" or "general".
        parts: percept -> the index of the candidate it takes in that percept's ranked list.
        grown: its region's boxes, one per percept it restricts.
        floor: for a new model, the boxes of the library's most specific region of the
            group, which its predictions count as holding at least as much as (None: no bound).
        answers: what the answered examples cost it (log epsilon - log(1 - epsilon) for
            each it had to grow for).
        log_prior: its log prior weight against the group's other hypotheses (a new place
            in one of a frame group's F frames: -log F).
    """

    name: str
    kind: str
    parts: Mapping[str, int]
    grown: tuple[Grown, ...]
    floor: tuple[Grown, ...] | None = None
    answers: float = 0.0
    log_prior: float = 0.0


def answers_missed(grow: Mapping[str, Callable[[FloatArray], PerceptModel]], X: Mapping[str, FloatArray],
                   Y: Mapping[str, FloatArray]) -> int:
    """How many answered examples Y (q per percept, aligned) a region did not hold when grown,
    percept by percept (`grow`), to the objects X and the answers before each: every percept's
    part must hold an answer for the whole region to."""
    q = len(Y[next(iter(grow))])
    return sum(not all(grow[p](np.vstack([X[p], Y[p][:j]])).membership(Y[p][j:j + 1])[0] for p in grow)
               for j in range(q))


def fixed(model: PerceptModel, X: FloatArray, U: FloatArray, perms: npt.NDArray[np.int_]) -> Grown:
    inside = model.membership(X).astype(bool)[perms]
    held = model.membership(U).astype(bool)
    return Grown(inside, np.broadcast_to(held, inside.shape + held.shape))


def extended(model: PerceptModel, X: FloatArray, U: FloatArray, perms: npt.NDArray[np.int_], pad: float) -> Grown:
    """The concept's box, grown (in its own frame) to hold the values before each."""
    P = ((X - model.mean_) @ model.components_.T)[perms]  # (p, n, m)
    lo, hi = grown_bounds(model, P, pad)
    inside = np.all((P > lo) & (P < hi), axis=-1)
    Q = (U - model.mean_) @ model.components_.T  # (N, m)
    held = np.all((Q[None, None] > lo[:, :, None]) & (Q[None, None] < hi[:, :, None]), axis=-1)
    return Grown(inside, held)


def new(X: FloatArray, U: FloatArray, perms: npt.NDArray[np.int_], c: float, sigma_floor: float,
        axes: str = PCA) -> Grown:
    """New models fitted to the values before each (the first predicted by the universe)."""
    Xp = X[perms]  # (p, n, m)
    p, n, _ = Xp.shape
    mean, vectors, tau = prefix_boxes(Xp, c=c, sigma_floor=sigma_floor, axes=axes)
    proj = np.einsum("pkm,pkmi->pki", Xp[:, 1:] - mean, vectors)
    inside = np.ones((p, n), dtype=bool)
    inside[:, 1:] = np.all(np.abs(proj) < tau, axis=-1)
    held = np.ones((p, n, len(U)), dtype=bool)
    projU = np.einsum("um,pkmi->pkui", U, vectors) - np.einsum("pkm,pkmi->pki", mean, vectors)[:, :, None, :]
    held[:, 1:] = np.all(np.abs(projU) < tau[:, :, None, :], axis=-1)
    return Grown(inside, held)


def kind_group(
    rows: Mapping[str, Sequence[tuple[object, PerceptModel]]],
    X: Mapping[str, FloatArray],
    U: Mapping[str, FloatArray],
    perms: npt.NDArray[np.int_],
    sources: Mapping[str, Mapping[str, int]],
    *,
    pads: Mapping[str, float],
    new_model: Callable[[str, FloatArray], PerceptModel],
    c: float,
    sigma_floors: Mapping[str, float],
    given: Mapping[str, FloatArray] | None = None,
    surprise: float = 0.0,
) -> list[GroupHypothesis]:
    """The hypotheses of a kind group: "any kind", each source's kind, its extension, a new
    kind.

    Args:
        rows: percept -> its ranked candidates (CandidateScore, model), as
            `GoalLearner._choose` made them: each has one GENERAL and one NEW row, and an
            EXTENSION row (`extends` the concept's id) for a concept that does not hold the
            examples.
        X, U: percept -> (n, m) the objects' values and (N, m) what was seen, the rows of
            every percept the same objects (X in the order `perms` permutes).
        perms: the orderings the fitted regions are scored over.
        sources: a source's name -> percept -> the index of its CONCEPT row.
        pads, new_model, c, sigma_floors: how each percept's regions grow and are fitted.
        given: percept -> (q, m) answered examples besides X (aligned), which a fitted kind
            grows to hold, each one it had to grow for costing `surprise`.
    """
    members = list(rows)
    q = 0 if not given else len(next(iter(given.values())))
    examples = {p: X[p] if not q else np.vstack([X[p], given[p]]) for p in members}

    def index(p: str, kind: str, extends: str | None = None) -> int:
        return next(i for i, (s, _) in enumerate(rows[p]) if s.kind == kind and (extends is None or s.extends == extends))

    def answers(region: Callable[[str, FloatArray], PerceptModel]) -> float:
        # Each answer predicted by the whole kind grown to the objects and answers before it.
        return surprise * answers_missed({p: (lambda V, p=p: region(p, V)) for p in members}, X, given)

    general = {p: index(p, GENERAL) for p in members}
    out = [GroupHypothesis("any kind", GENERAL, dict(general),
                           tuple(fixed(rows[p][general[p]][1], X[p], U[p], perms) for p in members))]
    smallest: tuple[Grown, ...] | None = None
    smallest_share = math.inf
    for name, concepts in sources.items():
        parts = {p: concepts.get(p, general[p]) for p in members}
        grown = {p: fixed(rows[p][k][1], X[p], U[p], perms) for p, k in parts.items() if p in concepts}
        held = np.logical_and.reduce([g.universe[0, 0] for g in grown.values()])
        if held.mean() < smallest_share:
            smallest, smallest_share = tuple(grown.values()), float(held.mean())
        out.append(GroupHypothesis(f"{name}'s kind", CONCEPT, parts, tuple(grown.values())))
        short = [p for p in concepts if not rows[p][concepts[p]][1].membership(examples[p]).all()]
        if not short:
            continue
        ext_parts = {**parts, **{p: index(p, EXTENSION, rows[p][concepts[p]][0].concept_id) for p in short}}
        ext = {p: extended(rows[p][concepts[p]][1], X[p], U[p], perms, pads[p]) if p in short else g
               for p, g in grown.items()}
        cost = answers(lambda p, V: rows[p][concepts[p]][1].extended(V, pad=pads[p]) if p in short
                       else rows[p][parts[p]][1]) if q else 0.0
        out.append(GroupHypothesis(f"{name}'s kind, extended", EXTENSION, ext_parts, tuple(ext.values()),
                                   answers=cost))
    news = tuple(new(X[p], U[p], perms, c, sigma_floors[p]) for p in members)
    out.append(GroupHypothesis("a new kind", NEW, {p: index(p, NEW) for p in members}, news, floor=smallest,
                               answers=answers(new_model) if q else 0.0))
    return out
