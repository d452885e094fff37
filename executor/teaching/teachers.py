"""Simulated teachers: people with habits who demonstrate a task.

A teacher looks at the table, picks a qualifying object that does not yet satisfy the task
(by habit: the one farthest from the target, as the paper's T2 teachers did, the nearest
one, or any), and puts it in the target region around a personal preferred spot with a
personal spread and way of turning it. The profiles live in scenarios/teachers.yaml.

The choices are numpy only; recording what the robot sees of a demonstration (rendering,
physics, perception) is executor/teaching/recording.py.

No `from __future__ import annotations` here: the profiles are loaded with yaml_load_typed.
"""

import dataclasses as dc
import math
from pathlib import Path

import numpy as np
import numpy.typing as npt

from executor.world.footprints import convex_distance, polygon_inside
from executor.world.layout import footprint
from executor.world.scenario import SCENARIOS_DIR, Scenario
from executor.world.tasks import (
    ObjectTruth,
    ShelfPose,
    marker_polygon,
    qualifies,
    region,
    rests_in,
    satisfies,
    shelf_polygon,
    table_polygon,
    true_region,
)
from executor.world.typed_yaml import ScenarioError, load_typed_file

DEFAULT_TEACHERS = SCENARIOS_DIR / "teachers.yaml"
CHOICES = ("farthest", "nearest", "random")
# The gap a person leaves between the object they set down and its neighbours (m).
HAND_CLEARANCE = 0.008
# ... and the shelf, whose 12 cm top would hide part of an object closer than ~2 cm from
# the camera (m).
SHELF_CLEARANCE = 0.03
TURNS = ("keep", "square", "any")


@dc.dataclass(kw_only=True)
class TeacherProfile:
    """One simulated person's habits."""

    # Who it is (used as the demonstrations' teacher id).
    name: str = ""
    # Preferred spot in the target region, in the region's own frame scaled to [-1, 1]:
    # (depth, width) of the shelf top in the shelf's frame, or of the table half in W.
    bias: list[float] = dc.field(default_factory=lambda: [0.0, 0.0])
    # Standard deviation of where the object lands around the preferred spot (m).
    spread: float = 0.03
    # Which object to move: "farthest" from the target, "nearest" to the robot's side of
    # the table, or "random".
    choice: str = "random"
    # How the object is turned: "keep" its yaw, "square" it with the table's edges, "any".
    turn: str = "keep"
    # Standard deviation of the yaw the hand adds (degrees).
    yaw_noise_deg: float = 10.0
    # How far inside the region's edges the teacher keeps the object's centre (m).
    care: float = 0.02


@dc.dataclass(kw_only=True)
class TeacherSet:
    """The YAML format of a teachers file."""

    # Demonstrations each teacher gives per task (the paper: 8).
    demonstrations_per_task: int = 8
    # The share of qualifying objects already satisfying the task in a fresh layout.
    satisfied_share: float = 0.3
    teachers: list[TeacherProfile] = dc.field(default_factory=list)


def load_teachers(path: str | Path | None = None) -> TeacherSet:
    """Read and check a teachers file (default: scenarios/teachers.yaml)."""
    path = Path(path) if path is not None else DEFAULT_TEACHERS
    teachers = load_typed_file(TeacherSet, path, what="teachers")
    where = str(path)
    if teachers.demonstrations_per_task < 1:
        raise ScenarioError("demonstrations_per_task", f"must be >= 1, got {teachers.demonstrations_per_task!r}", path=where)
    if not 0.0 <= teachers.satisfied_share < 1.0:
        raise ScenarioError("satisfied_share", f"must be in [0, 1), got {teachers.satisfied_share!r}", path=where)
    if not teachers.teachers:
        raise ScenarioError("teachers", "the file defines no teacher", path=where)
    names = [t.name for t in teachers.teachers]
    if len(set(names)) != len(names) or not all(names):
        raise ScenarioError("teachers", f"every teacher needs a unique, non-empty name; got {names}", path=where)
    for i, t in enumerate(teachers.teachers):
        key = f"teachers[{i}]"
        if t.choice not in CHOICES:
            raise ScenarioError(f"{key}.choice", f"expected one of {CHOICES}, got {t.choice!r}", path=where)
        if t.turn not in TURNS:
            raise ScenarioError(f"{key}.turn", f"expected one of {TURNS}, got {t.turn!r}", path=where)
        if len(t.bias) != 2 or not all(-1.0 <= b <= 1.0 for b in t.bias):
            raise ScenarioError(f"{key}.bias", f"expected two numbers in [-1, 1], got {t.bias!r}", path=where)
        if not (t.spread > 0 and t.care >= 0 and t.yaw_noise_deg >= 0):
            raise ScenarioError(key, "spread must be > 0, care and yaw_noise_deg >= 0", path=where)
    return teachers


class NothingToDemonstrate(RuntimeError):
    """No qualifying object at the task's source still needs moving."""


def choose_object(
    objects: list[ObjectTruth],
    task: str,
    scenario: Scenario,
    shelf: ShelfPose,
    profile: TeacherProfile,
    rng: np.random.Generator,
) -> ObjectTruth:
    """The object the teacher moves: qualifying, at the task's source, not yet satisfying."""
    spec = scenario.tasks[task]
    source = region("shelf_top" if spec.source == "shelf" else "table", scenario, shelf)
    target = true_region(spec, scenario, shelf)
    movable = [
        o for o in objects
        if qualifies(o, spec) and not satisfies(o, spec, scenario, shelf) and source.contains(o.X_WO[:2, 3])
        and abs(o.X_WO[2, 3] - source.surface_z) < 0.1
    ]
    if not movable:
        raise NothingToDemonstrate(f"no object of {task} ({spec.description}) is left to move")
    if profile.choice == "random":
        return movable[int(rng.integers(len(movable)))]
    distance = np.array([-target.signed_distance(o.X_WO[:2, 3]) for o in movable])
    if profile.choice == "farthest":
        return movable[int(np.argmax(distance))]
    return movable[int(np.argmin([np.linalg.norm(o.X_WO[:2, 3]) for o in movable]))]


def _region_frame(task: str, scenario: Scenario, shelf: ShelfPose) -> tuple[npt.NDArray, npt.NDArray, float]:
    """Centre, half-extent and yaw of the target region's own frame: the shelf top, or the
    band of a table half beside the shelf (where a person sets things down "on the left
    side", rather than in the gaps in front of and behind the shelf)."""
    spec = scenario.tasks[task]
    if spec.target == "shelf_top":
        return np.array([shelf.x, shelf.y]), 0.5 * np.asarray(scenario.shelf.size), shelf.yaw
    lo, hi = (b.copy() for b in true_region(spec, scenario, shelf).bounds())
    shelf_y = shelf_polygon(scenario, shelf)[:, 1]
    # Halfway between the table's mid-line and the band beside the shelf: people use the
    # gaps in front of and behind the shelf too, but less.
    if spec.target == "table_left":
        lo[1] = min(lo[1] + 0.5 * max(0.0, shelf_y.max() + SHELF_CLEARANCE - lo[1]), hi[1])
    elif spec.target == "table_right":
        hi[1] = max(hi[1] - 0.5 * max(0.0, hi[1] - (shelf_y.min() - SHELF_CLEARANCE)), lo[1])
    return 0.5 * (lo + hi), 0.5 * (hi - lo), 0.0


def choose_target(
    obj: ObjectTruth,
    others: list[ObjectTruth],
    task: str,
    scenario: Scenario,
    shelf: ShelfPose,
    profile: TeacherProfile,
    rng: np.random.Generator,
    *,
    attempts: int = 600,
) -> npt.NDArray[np.float64]:
    """Where the teacher puts the object: its pose X_WO (4 x 4) resting in the target region.

    The spot is drawn around the teacher's preferred point with their spread (widening,
    then anywhere in the region, when neighbours are in the way), kept `care` inside the
    region, on its support, and clear of the other objects; the yaw follows the teacher's
    habit unless the object must be turned to fit.

    Raises:
        NothingToDemonstrate: the region has no free spot for the object.
    """
    spec = scenario.tasks[task]
    kind = scenario.kinds[obj.kind]
    target = true_region(spec, scenario, shelf)
    on_shelf = spec.target == "shelf_top"
    support = shelf_polygon(scenario, shelf) if on_shelf else table_polygon(scenario)
    centre, half, frame_yaw = _region_frame(task, scenario, shelf)
    c, s = math.cos(frame_yaw), math.sin(frame_yaw)
    R = np.array([[c, -s], [s, c]])
    preferred = centre + R @ (np.asarray(profile.bias) * half * 0.85)
    yaw_now = math.atan2(obj.X_WO[1, 0], obj.X_WO[0, 0])
    outlines = [footprint(scenario.kinds[o.kind], o.X_WO[:2, 3], math.atan2(o.X_WO[1, 0], o.X_WO[0, 0])) for o in others]
    fixture = marker_polygon(scenario, shelf) if on_shelf else shelf_polygon(scenario, shelf)
    lay = scenario.layout
    lo, hi = target.bounds()
    for k in range(attempts):
        if k < 0.7 * attempts:
            # Near the preferred spot when it is free; further out, as a person would, when
            # other objects are in the way.
            p = preferred + rng.normal(0.0, profile.spread * (1.0 + 4.0 * k / attempts), 2)
        else:
            p = rng.uniform(lo, hi)  # anywhere it fits, when the table is crowded
        if target.signed_distance(p) < profile.care:
            continue
        if profile.turn == "keep" and k < 0.3 * attempts:
            yaw = yaw_now
        elif profile.turn == "square" and k < 0.3 * attempts:
            yaw = frame_yaw + (math.pi / 2) * round((yaw_now - frame_yaw) / (math.pi / 2))
        else:
            yaw = float(rng.uniform(-math.pi, math.pi))  # turned to fit
        yaw += math.radians(profile.yaw_noise_deg) * float(rng.normal())
        outline = footprint(kind, p, yaw)
        margin = lay.shelf_margin if on_shelf else lay.table_margin
        if not polygon_inside(outline, support, margin):
            continue
        if any(convex_distance(outline, o) < HAND_CLEARANCE for o in outlines):
            continue
        # Off the marker on the shelf top; clear of the shelf on the table.
        if convex_distance(outline, fixture) < (HAND_CLEARANCE if on_shelf else SHELF_CLEARANCE):
            continue
        X = np.eye(4)
        X[:2, :2] = [[math.cos(yaw), -math.sin(yaw)], [math.sin(yaw), math.cos(yaw)]]
        X[:3, 3] = [p[0], p[1], target.surface_z + 0.5 * kind.size[2]]
        return X
    raise NothingToDemonstrate(f"{profile.name} found no free spot for {obj.name} in {spec.target}")


def blocking_objects(
    others: list[ObjectTruth], task: str, scenario: Scenario, shelf: ShelfPose, profile: TeacherProfile
) -> list[ObjectTruth]:
    """The objects in the task's target region that the task does not concern (they do not
    qualify), nearest the teacher's preferred spot first: what a person clears away when
    there is no room to set the task's object down."""
    spec = scenario.tasks[task]
    target = true_region(spec, scenario, shelf)
    centre, half, frame_yaw = _region_frame(task, scenario, shelf)
    c, s = math.cos(frame_yaw), math.sin(frame_yaw)
    preferred = centre + np.array([[c, -s], [s, c]]) @ (np.asarray(profile.bias) * half * 0.85)
    inside = [o for o in others if not qualifies(o, spec) and rests_in(o, target, scenario)]
    return sorted(inside, key=lambda o: (float(np.linalg.norm(o.X_WO[:2, 3] - preferred)), o.name))


def spot_outside_target(
    obj: ObjectTruth,
    others: list[ObjectTruth],
    task: str,
    scenario: Scenario,
    shelf: ShelfPose,
    rng: np.random.Generator,
    *,
    attempts: int = 1000,
) -> npt.NDArray[np.float64] | None:
    """A resting pose X_WO for `obj` outside the task's target region, clear of the other
    objects: on the table (clear of the shelf) or else on the shelf top (off its marker),
    nearest where it lies first (a person moves a blocking object aside, not across the
    room); None when there is none."""
    spec = scenario.tasks[task]
    kind = scenario.kinds[obj.kind]
    target = true_region(spec, scenario, shelf)
    outlines = [footprint(scenario.kinds[o.kind], o.X_WO[:2, 3], math.atan2(o.X_WO[1, 0], o.X_WO[0, 0])) for o in others]
    lay = scenario.layout
    surfaces = [
        (region("table", scenario, shelf), table_polygon(scenario), lay.table_margin, shelf_polygon(scenario, shelf), SHELF_CLEARANCE),
        (region("shelf_top", scenario, shelf), shelf_polygon(scenario, shelf), lay.shelf_margin, marker_polygon(scenario, shelf), HAND_CLEARANCE),
    ]
    for area, support, margin, fixture, clearance in surfaces:
        if area.name == spec.target:
            continue
        lo, hi = area.bounds()
        candidates = rng.uniform(lo, hi, (attempts, 2))
        yaws = rng.uniform(-math.pi, math.pi, attempts)
        order = np.argsort(np.linalg.norm(candidates - obj.X_WO[:2, 3], axis=1), kind="stable")
        for k in order:
            p, yaw = candidates[k], float(yaws[k])
            # Clearly outside the target (and its margin), so the region has room afterwards.
            if target.signed_distance(p) > -lay.region_margin or not area.contains(p):
                continue
            outline = footprint(kind, p, yaw)
            if not polygon_inside(outline, support, margin) or convex_distance(outline, fixture) < clearance:
                continue
            if any(convex_distance(outline, o) < HAND_CLEARANCE for o in outlines):
                continue
            X = np.eye(4)
            X[:2, :2] = [[math.cos(yaw), -math.sin(yaw)], [math.sin(yaw), math.cos(yaw)]]
            X[:3, 3] = [p[0], p[1], area.surface_z + 0.5 * kind.size[2]]
            return X
    return None


def make_room(
    obj: ObjectTruth,
    objects: list[ObjectTruth],
    task: str,
    scenario: Scenario,
    shelf: ShelfPose,
    profile: TeacherProfile,
    rng: np.random.Generator,
    *,
    max_moves: int = 4,
) -> list[tuple[str, npt.NDArray[np.float64]]]:
    """What a person who finds no free spot for `obj` in the target does first: move objects
    the task does not concern out of the target region, one at a time, until there is room.

    Of the blocking objects (`blocking_objects`), the first whose removal alone leaves a
    free spot goes first; when none does, the one nearest the preferred spot. Each goes to
    the nearest free spot on the table outside the target (`spot_outside_target`).

    Returns:
        The moves (object name, new resting pose X_WO), in order; empty when there was room.

    Raises:
        NothingToDemonstrate: `max_moves` moves, or no blocking object left, and still no room.
    """
    scene = {o.name: o for o in objects}
    moves: list[tuple[str, npt.NDArray[np.float64]]] = []

    def fits(without: str | None) -> bool:
        # Tried on a generator of its own, so that a look does not change the teacher's stream.
        look = np.random.default_rng(rng.integers(2**63))
        others = [o for n, o in scene.items() if n not in (obj.name, without)]
        try:
            choose_target(obj, others, task, scenario, shelf, profile, look, attempts=200)
            return True
        except NothingToDemonstrate:
            return False

    while not fits(None):
        others = [o for n, o in scene.items() if n != obj.name]
        blockers = blocking_objects(others, task, scenario, shelf, profile)
        if len(moves) >= max_moves or not blockers:
            raise NothingToDemonstrate(
                f"{profile.name} found no free spot for {obj.name} in {scenario.tasks[task].target}"
                + (f", even after moving {', '.join(n for n, _ in moves)} aside" if moves else "")
            )
        blocker = next((b for b in blockers if fits(b.name)), blockers[0])
        spot = spot_outside_target(blocker, [o for n, o in scene.items() if n != blocker.name], task, scenario, shelf, rng)
        if spot is None:
            raise NothingToDemonstrate(f"{profile.name} found no spot outside {scenario.tasks[task].target} for {blocker.name}")
        scene[blocker.name] = dc.replace(blocker, X_WO=spot)
        moves.append((blocker.name, spot))
    return moves
