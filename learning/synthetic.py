"""A small synthetic tabletop, in numbers only: world states without a simulator.

Objects of four kinds (tea bags, markers, pill bottles, books) in five colours lie on a
table with a transportable shelf; a demonstration moves one qualifying object into a
target region, with a teacher's bias and spread, and every percept gets a little sensor
noise (below its threshold). It stands in for the simulated camera where a test, a
benchmark or a first look at the learner wants data in milliseconds; the tasks mirror the
paper's T1-T5.
"""

import dataclasses
import math

import numpy as np

from perception.percepts import BASE_PERCEPTS, HUE_BINS, PerceptSet
from perception.state import Belief, Demonstration, WorldState

# Footprint of each kind as the overhead camera's perception reports it: (width, height)
# of the moment ellipse (2/sqrt(3) x the sides of a rectangle, the diameter of a disc, m),
# corners of the simplified contour, area (m^2).
KINDS = {
    "teabag": (0.075, 0.087, 4, 0.0050),
    "marker": (0.021, 0.156, 4, 0.0024),
    "pill_bottle": (0.042, 0.042, 8, 0.0014),
    "book": (0.098, 0.150, 4, 0.0113),
}
# The hue bin each colour peaks in (16 bins over OpenCV's 0-180 hue range).
COLOURS = {"red": 0, "orange": 1, "yellow": 2, "green": 5, "blue": 9, "purple": 12}

TABLE_X = (0.30, 0.72)
TABLE_Y = (-0.42, 0.42)
SHELF_SIZE = (0.20, 0.30)  # shelf-frame x (depth) and y (width), m
SHELF_REGION_X = (0.56, 0.62)
SHELF_REGION_Y = (-0.08, 0.08)


@dataclasses.dataclass(frozen=True)
class SyntheticTask:
    """A task of the synthetic tabletop: which objects qualify, and where they go."""

    name: str
    kinds: tuple[str, ...]
    colours: tuple[str, ...]
    source: str  # "table" or "shelf": where qualifying objects start
    target: str  # "shelf", "right" (y < 0) or "left" (y > 0)


TASKS = {
    "T1": SyntheticTask("T1", ("marker",), tuple(COLOURS), "table", "shelf"),
    "T2": SyntheticTask("T2", ("teabag",), ("green",), "table", "right"),
    "T3": SyntheticTask("T3", ("teabag",), ("green",), "table", "shelf"),
    "T4": SyntheticTask("T4", ("teabag",), tuple(COLOURS), "table", "right"),
    "T5": SyntheticTask("T5", ("marker", "teabag"), tuple(COLOURS), "shelf", "left"),
}


def _hue(colour: str, rng: np.random.Generator) -> np.ndarray:
    hist = np.zeros(HUE_BINS)
    peak = COLOURS[colour]
    hist[peak] = 0.8 + rng.normal(0, 0.01)
    hist[(peak + 1) % HUE_BINS] = 0.12 + rng.normal(0, 0.005)
    hist[(peak - 1) % HUE_BINS] = 0.08 + rng.normal(0, 0.005)
    hist = np.clip(hist, 0, None)
    return hist / hist.sum()


@dataclasses.dataclass
class _Object:
    kind: str
    colour: str
    p_W: np.ndarray  # (x, y) on the table, robot frame


@dataclasses.dataclass
class _Shelf:
    p_W: np.ndarray
    yaw: float

    def to_shelf(self, p_W: np.ndarray) -> np.ndarray:
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        d = p_W - self.p_W
        return np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1]])

    def to_world(self, p_S: np.ndarray) -> np.ndarray:
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        return self.p_W + np.array([c * p_S[0] - s * p_S[1], s * p_S[0] + c * p_S[1]])

    def contains(self, p_W: np.ndarray, margin: float = 0.0) -> bool:
        p = self.to_shelf(p_W)
        return abs(p[0]) < SHELF_SIZE[0] / 2 - margin and abs(p[1]) < SHELF_SIZE[1] / 2 - margin


def _belief(obj: _Object, shelf: _Shelf, index: int, rng: np.random.Generator, percepts: PerceptSet) -> Belief:
    w, h, corners, area = KINDS[obj.kind]
    noise = {name: percepts[name].eps * 0.12 for name in percepts}
    values = {
        "width": [w + rng.normal(0, noise["width"])],
        "height": [h + rng.normal(0, noise["height"])],
        "corners": [float(corners)],
        "area": [area + rng.normal(0, noise["area"])],
        "hue": _hue(obj.colour, rng),
        "location": obj.p_W + rng.normal(0, noise["location"], 2),
        "shelf_location": shelf.to_shelf(obj.p_W) + rng.normal(0, noise["shelf_location"], 2),
    }
    return Belief(id=f"b{index}", values=values, truth=f"{obj.colour}_{obj.kind}")


def _state(objects: list[_Object], shelf: _Shelf, rng: np.random.Generator, percepts: PerceptSet) -> WorldState:
    return WorldState(tuple(_belief(o, shelf, i, rng, percepts) for i, o in enumerate(objects)))


def _in_target(task: SyntheticTask, p_W: np.ndarray, shelf: _Shelf) -> bool:
    if task.target == "shelf":
        return shelf.contains(p_W)
    if shelf.contains(p_W, margin=-0.03):
        return False
    return p_W[1] < -0.05 if task.target == "right" else p_W[1] > 0.05


def _sample_target(task: SyntheticTask, shelf: _Shelf, bias: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    for _ in range(200):
        if task.target == "shelf":
            p_S = np.clip(bias * 0.05 + rng.normal(0, 0.025, 2), [-0.07, -0.12], [0.07, 0.12])
            return shelf.to_world(p_S)
        x = np.clip(0.45 + bias[0] * 0.1 + rng.normal(0, 0.06), TABLE_X[0] + 0.03, TABLE_X[1] - 0.03)
        side = -1.0 if task.target == "right" else 1.0
        y = side * np.clip(0.25 + bias[1] * 0.06 + rng.normal(0, 0.07), 0.10, TABLE_Y[1] - 0.03)
        p = np.array([x, y])
        if _in_target(task, p, shelf):
            return p
    raise RuntimeError("no target position found")


def make_demonstrations(
    task: str,
    *,
    n: int = 8,
    teachers: int = 5,
    seed: int = 0,
    objects: int = 8,
    percepts: PerceptSet = BASE_PERCEPTS,
) -> list[Demonstration]:
    """Demonstrations of a synthetic task: `n` per teacher, reproducible from `seed`.

    Each demonstration starts from a random layout holding at least one qualifying object
    at its source (the table, or the shelf for T5) that does not yet satisfy the task; the
    teacher moves one such object, preferring those far from the target (as the paper's T2
    teachers did), to a point of the target region drawn around a personal bias.
    """
    if task not in TASKS:
        raise ValueError(f"task={task!r} is not a synthetic task; choose one of {sorted(TASKS)}")
    spec = TASKS[task]
    rng = np.random.default_rng(seed)
    demos = []
    for t in range(teachers):
        teacher = f"teacher{t + 1}"
        bias = rng.uniform(-1, 1, 2)
        for k in range(n):
            shelf = _Shelf(
                np.array([rng.uniform(*SHELF_REGION_X), rng.uniform(*SHELF_REGION_Y)]), rng.uniform(-0.3, 0.3)
            )
            layout = _layout(spec, shelf, objects, rng)
            movable = [
                i for i, o in enumerate(layout)
                if o.kind in spec.kinds and o.colour in spec.colours and not _in_target(spec, o.p_W, shelf)
                and (shelf.contains(o.p_W) if spec.source == "shelf" else not shelf.contains(o.p_W, margin=-0.03))
            ]
            # Teachers pick the qualifying object farthest from the target side.
            key = (lambda i: layout[i].p_W[1]) if spec.target == "right" else (lambda i: -layout[i].p_W[1])
            pick = max(movable, key=key) if spec.target in ("right", "left") else movable[rng.integers(len(movable))]
            start = _state(layout, shelf, rng, percepts)
            layout[pick] = dataclasses.replace(layout[pick], p_W=_sample_target(spec, shelf, bias, rng))
            end = _state(layout, shelf, rng, percepts)
            demos.append(Demonstration(start, end, teacher=teacher, task=task, id=f"{task}-{teacher}-{k + 1}"))
    return demos


def _layout(spec: SyntheticTask, shelf: _Shelf, count: int, rng: np.random.Generator) -> list[_Object]:
    """Random objects, non-overlapping, with at least one qualifying object at its source."""
    objects: list[_Object] = []

    def free(p: np.ndarray) -> bool:
        return all(np.linalg.norm(p - o.p_W) > 0.09 for o in objects)

    def place(kind: str, colour: str, on_shelf: bool) -> None:
        for _ in range(200):
            if on_shelf:
                p = shelf.to_world(rng.uniform([-0.06, -0.1], [0.06, 0.1]))
            else:
                p = rng.uniform([TABLE_X[0], TABLE_Y[0]], [TABLE_X[1], TABLE_Y[1]])
                if spec.target in ("right", "left") and kind in spec.kinds and colour in spec.colours:
                    # Qualifying objects start on the far side, so the task is not yet done.
                    if (p[1] < 0) == (spec.target == "right"):
                        p[1] = -p[1]
                if shelf.contains(p, margin=-0.06):
                    continue
            if free(p):
                objects.append(_Object(kind, colour, p))
                return

    on_shelf = spec.source == "shelf"
    place(spec.kinds[rng.integers(len(spec.kinds))], spec.colours[rng.integers(len(spec.colours))], on_shelf)
    kinds = [k for k in KINDS if k != "book"]
    for _ in range(count * 10):
        if len(objects) >= count:
            break
        place(kinds[rng.integers(len(kinds))], list(COLOURS)[rng.integers(len(COLOURS))], False)
    return objects
