"""Automatic labels for grounded concepts, from the simulator's ground truth.

A concept is compared with every ground-truth category of its base percept: object kinds
for the shape percepts (width, height, corners, area), colours for hue, and regions of
the table for the two locations (for `shelf_location`, the regions seen from the shelf's
frame over many shelf poses). Its label is the category it matches best by balanced
accuracy (the share of the category's values it accepts, averaged with the share of the
other categories' values it rejects), or "any ..." / "anywhere ..." when it accepts
nearly everything. Labels are for people reading results; the learner never uses them.
"""

import math
from collections.abc import Iterable, Sequence

import numpy as np
import numpy.typing as npt

from executor.world.layout import sample_shelf_pose
from executor.world.scenario import Scenario
from executor.world.tasks import region
from learning.concepts import Concept
from perception.state import Dataset

SHAPE_PERCEPTS = ("width", "height", "corners", "area")
REGION_NAMES = {
    "table_left": "left side of the table",
    "table_right": "right side of the table",
    "shelf_top": "on the shelf",
}
ANYWHERE = {"location": "anywhere on the table", "shelf_location": "anywhere around the shelf",
            "hue": "any colour"}
# A concept accepting at least this share of every category is "any ...".
BROAD = 0.8


def _kind_names(scenario: Scenario) -> dict[str, str]:
    return {k: k.replace("teabag", "tea bag").replace("_", " ") for k in scenario.kinds}


def category_values(
    percept: str, scenario: Scenario, datasets: Iterable[Dataset], *, seed: int = 0, per_region: int = 400
) -> dict[str, npt.NDArray[np.float64]]:
    """Ground-truth samples of a percept's values by category name."""
    if percept in ("location", "shelf_location"):
        return _region_values(percept, scenario, seed=seed, per_region=per_region)
    by_category: dict[str, list[npt.NDArray[np.float64]]] = {}
    names = _kind_names(scenario)
    known = {o.name: o for o in scenario.objects}
    for ds in datasets:
        for demo in ds.demonstrations:
            for state in (demo.start, demo.end):
                for b in state.beliefs:
                    # Only beliefs matched to the scenario's own objects carry ground truth (a
                    # real robot's dataset has none, and its concepts stay unlabelled).
                    spec = known.get(b.truth) if b.truth is not None else None
                    if spec is None or percept not in b.values:
                        continue
                    category = spec.colour if percept == "hue" else names[spec.kind]
                    by_category.setdefault(category, []).append(b.values[percept])
    return {k: np.array(v) for k, v in by_category.items()}


def _region_values(percept: str, scenario: Scenario, *, seed: int, per_region: int) -> dict[str, npt.NDArray[np.float64]]:
    rng = np.random.default_rng(seed)
    out: dict[str, list[npt.NDArray[np.float64]]] = {name: [] for name in REGION_NAMES}
    poses = [sample_shelf_pose(scenario, rng) for _ in range(40)]
    for name in REGION_NAMES:
        for shelf in poses:
            area = region(name, scenario, shelf)
            lo, hi = area.bounds()
            points = rng.uniform(lo, hi, (4 * per_region // len(poses), 2))
            points = points[np.asarray(area.contains(points), dtype=bool)]
            out[name].append(points if percept == "location" else shelf.to_shelf(points))
    return {REGION_NAMES[k]: np.vstack(v) for k, v in out.items()}


def auto_label(concept: Concept, categories: dict[str, npt.NDArray[np.float64]]) -> tuple[str | None, float]:
    """The best-matching category and its balanced accuracy (None when no category has
    values)."""
    accepted = {k: float(np.mean(concept.model.membership(v))) for k, v in categories.items() if len(v)}
    if not accepted:
        return None, 0.0
    if len(accepted) > 1 and min(accepted.values()) >= BROAD:
        broad = ANYWHERE.get(concept.base_percept, "any object")
        return broad, min(accepted.values())
    wide = sorted((k for k, share in accepted.items() if share >= BROAD), key=lambda k: -accepted[k])
    if len(wide) > 1:
        # It fits several categories alike (tea bags and markers both show 4 corners).
        return " or ".join(wide), min(accepted[k] for k in wide)
    best, score = None, -math.inf
    for k, share in accepted.items():
        others = [v for o, v in accepted.items() if o != k]
        balanced = 0.5 * (share + (1.0 - float(np.mean(others)))) if others else share
        if balanced > score:
            best, score = k, balanced
    return best, score


def label_concepts(concepts: Sequence[Concept], scenario: Scenario, dataset: Dataset | None = None) -> None:
    """Set `auto_label` of each concept from the ground truth (kept unless it changes)."""
    datasets = [dataset] if dataset is not None else []
    cache: dict[str, dict[str, npt.NDArray[np.float64]]] = {}
    for c in concepts:
        if c.base_percept not in cache:
            cache[c.base_percept] = category_values(c.base_percept, scenario, datasets)
        label, _ = auto_label(c, cache[c.base_percept])
        c.auto_label = label
