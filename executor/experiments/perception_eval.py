"""Perception against the simulator's ground truth: the metrics of `grounded perception-report`.

The pipeline is set up as the rest of the executor sets it up (`executor.world.camera`),
the ground truth comes from `executor.experiments.perception_truth`.
`evaluate_perception(...)` renders seeded random layouts, runs the pipeline on each,
matches the beliefs to the objects' true poses and measures what `grounded
perception-report` prints (docs/design.md §3): recall, precision, location and size
errors, corner counts, hue peaks, the pipeline's time per frame, and each percept's noise.

Ground truth of the shape percepts is the percept of the exact footprint (rectangle or
disc, `perception.features.polygon_shape`), so the size error measures perception, not
the definition of the ellipse (whose axes exceed a rectangle's sides by 2/sqrt(3)).
"""

import dataclasses
import itertools
import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import numpy.typing as npt
from pydrake.systems.framework import Context

from executor.experiments.perception_truth import (
    CONTACT_SHARE,
    FULLY_VISIBLE_SHARE,
    Visibility,
    footprint_polygon,
    visible_shares,
    with_contacts,
)
from executor.world.camera import (
    CameraNoise,
    calibrate,
    match_beliefs,
    opencv_hue,
    perception_params,
)
from executor.world.diagram import World
from executor.world.layout import Layout, sample_layout
from executor.world.scenario import Scenario
from executor.world.tasks import ShelfPose
from perception.calibration import Calibration
from perception.features import polygon_shape
from perception.percepts import BASE_PERCEPTS, PerceptSet
from perception.pipeline import EmptyTable, Perceiver
from perception.state import WorldState

FloatArray = npt.NDArray[np.float64]


# `recall` counts the objects at least this share visible (`recall_all` every one in view).
VISIBLE_SHARE = 0.9


# The report's bins of visible share.
VISIBILITY_BINS = ("100%", "50-100%", "under 50%")


# The report's situations of an object.
SITUATIONS = ("on the table, clear", "on the shelf", "against the shelf's side", "touching another object")


# Runs of the pipeline per frame for its timing (the best one counts).
TIMING_RUNS = 3


@dataclasses.dataclass(frozen=True)
class ObjectRecord:
    """One object of one scene, as the simulator has it and as perception saw it.

    Attributes:
        scene: the scene's index.
        name: the object's name; kind and colour as in the scenario.
        support: "table" or "shelf".
        visible_share: share of its silhouette the camera sees (`Visibility.share`).
        in_view: some of its silhouette lies inside the image.
        contact: what the report's layout slid it against: "shelf", another object's
            name, or "" (clear of everything, as a seeded layout has it).
        true_xy: its true (x, y) in W; true_shelf_xy the same in the true shelf frame.
        true_width, true_height, true_area: the percepts of its exact footprint.
        hue_bin: the hue bin of its colour.
        belief: the matched belief's percept values (None when missed) and its merged flag.
    """

    scene: int
    name: str
    kind: str
    colour: str
    support: str
    visible_share: float
    in_view: bool
    contact: str
    true_xy: tuple[float, float]
    true_shelf_xy: tuple[float, float]
    true_width: float
    true_height: float
    true_area: float
    hue_bin: int
    values: dict[str, list[float]] | None
    merged: bool = False
    top_height: float | None = None
    true_top_height: float = 0.0

    @property
    def visible(self) -> bool:
        return self.visible_share >= VISIBLE_SHARE

    @property
    def visibility_bin(self) -> str:
        """Which of `VISIBILITY_BINS` its visible share falls in."""
        if self.visible_share >= FULLY_VISIBLE_SHARE:
            return "100%"
        return "50-100%" if self.visible_share >= 0.5 else "under 50%"

    @property
    def situation(self) -> str:
        """Which of `SITUATIONS` it is in."""
        if self.contact == "shelf":
            return "against the shelf's side"
        if self.contact:
            return "touching another object"
        return "on the shelf" if self.support == "shelf" else "on the table, clear"

    @property
    def found(self) -> bool:
        """A belief matched it (one-to-one: a blob of two objects matches only one)."""
        return self.values is not None

    def location_error(self) -> float:
        assert self.values is not None
        return float(np.hypot(*(np.asarray(self.values["location"]) - self.true_xy)))

    def size_error(self) -> float:
        """The larger of the width and height errors against the exact footprint's (m)."""
        assert self.values is not None
        return max(abs(self.values["width"][0] - self.true_width), abs(self.values["height"][0] - self.true_height))


@dataclasses.dataclass
class EvaluationData:
    """Everything `evaluate_perception` gathered, before it is summarised."""

    objects: list[ObjectRecord] = dataclasses.field(default_factory=list)
    beliefs: int = 0
    unmatched_beliefs: int = 0
    merged_beliefs: int = 0
    frame_ms: list[float] = dataclasses.field(default_factory=list)
    frame_ms_first: list[float] = dataclasses.field(default_factory=list)
    frame_cpu_ms: list[float] = dataclasses.field(default_factory=list)
    shelf_errors: list[tuple[float, float]] = dataclasses.field(default_factory=list)
    issues: list[str] = dataclasses.field(default_factory=list)
    # Percept differences of objects that did not move between two frames of one scene.
    unmoved_deltas: dict[str, list[float]] = dataclasses.field(default_factory=dict)
    # The same, by object name: (name, percept, ||v(after) - v(before)||).
    unmoved_records: list[tuple[str, str, float]] = dataclasses.field(default_factory=list)


def evaluate_perception(
    scenario: Scenario,
    *,
    scenes: int,
    seed: int,
    world: World | None = None,
    percepts: PerceptSet = BASE_PERCEPTS,
    noise: "CameraNoise | None" = None,
    empty_table: EmptyTable | None = None,
    contact_share: float = CONTACT_SHARE,
    progress: Callable[[int, int], None] | None = None,
) -> tuple[dict[str, Any], EvaluationData]:
    """Render `scenes` seeded random layouts, perceive each and compare with the truth.

    In each scene one object is then taken away and the scene perceived again, to measure
    how much the percepts of the objects that stayed put change between two frames. The
    renderer is deterministic, so without camera noise they do not change at all.

    Args:
        scenario: the world.
        scenes: how many layouts (>= 1).
        seed: seed of the layouts (scene i uses the i-th draw of one seeded generator).
        world: a world built from `scenario` (default: built here).
        percepts: the base percepts to compute.
        noise: sensor noise added to every rendered frame, as a real camera has; None for
            the scenario's injected noise (`faults.pixel_noise`, `faults.depth_noise`:
            none by default, the renderer's exact images).
        empty_table: frames of the empty table taken once for the session
            (`empty_table_capture`), or None: the pipeline gets the calibration alone.
        contact_share: the share of scenes with an object slid against the shelf's side,
            and (drawn apart) with two objects slid together (`with_contacts`).
        progress: called with (scenes done, scenes) after each scene.

    Returns:
        (summary, data): the figures as a JSON-ready dict (see `summarise`) and the raw
        per-object records.
    """
    if scenes < 1:
        raise ValueError(f"scenes={scenes!r} must be >= 1")
    from executor.world.diagram import build_world

    world = build_world(scenario) if world is None else world
    context = world.create_context()
    calibration = calibrate(world)
    camera = world.camera_model()
    params = perception_params(scenario)
    hue_bins = percepts["hue"].dim
    rng = np.random.default_rng(seed)
    # The sensor's own generator: layouts stay those of the seed with or without noise.
    sensor = CameraNoise(scenario.faults.pixel_noise, scenario.faults.depth_noise) if noise is None else noise
    noise_rng = np.random.default_rng([seed, 1])
    # The contacts' own generator too: the seed's layouts are those of any contact share.
    contact_rng = np.random.default_rng([seed, 2])
    data = EvaluationData()
    for scene in range(scenes):
        layout, contacts = with_contacts(scenario, sample_layout(scenario, rng), contact_rng, share=contact_share)
        world.apply_layout(context, layout)
        # A new perceiver per scene, as a recording or an execution makes one; it gets the
        # session's calibration (and empty-table frames) and the scene's frames, nothing else.
        perceiver = Perceiver(calibration, empty_table=empty_table, percepts=percepts, params=params)
        exact_rgb, exact_depth = world.render(context)
        rgb, depth = sensor.apply(exact_rgb, exact_depth, noise_rng)
        labels = world.render_labels(context)
        # The pipeline's own time: the first run straight after the render (caches cold),
        # and the best of that and two more, which leaves out what other processes on the
        # machine took from it.
        # Its processor time too, which waiting for a busy processor does not inflate.
        runs, cpu = [], []
        for _ in range(TIMING_RUNS):
            start, start_cpu = time.perf_counter(), time.process_time()
            state = perceiver.perceive(rgb, depth, time=float(scene))
            runs.append((time.perf_counter() - start) * 1000.0)
            cpu.append((time.process_time() - start_cpu) * 1000.0)
        data.frame_ms_first.append(runs[0])
        data.frame_ms.append(min(runs))
        data.frame_cpu_ms.append(min(cpu))
        data.issues.extend(f"scene {scene}: {issue}" for issue in state.issues)
        shares = visible_shares(world, context, camera, labels, exact_depth)
        matches = _record_scene(data, scene, scenario, layout, contacts, state, shares, hue_bins)
        _record_shelf(data, state, layout.shelf)
        _record_unmoved(data, world, context, layout, contacts, shares, perceiver, state, matches, rng, sensor,
                        noise_rng)
        if progress is not None:
            progress(scene + 1, scenes)
    summary = summarise(data, scenes=scenes, seed=seed, scenario=scenario, calibration=calibration, percepts=percepts)
    summary["background"] = perceiver.background
    summary["camera_noise"] = dataclasses.asdict(sensor)
    return summary, data


def _record_scene(
    data: EvaluationData,
    scene: int,
    scenario: Scenario,
    layout: Layout,
    contacts: dict[str, str],
    state: WorldState,
    shares: dict[str, Visibility],
    hue_bins: int,
) -> dict[str, str]:
    truths = {name: np.asarray(X)[:2, 3] for name, X in layout.poses.items()}
    matches = match_beliefs(state.beliefs, truths)
    by_object = {name: belief_id for belief_id, name in matches.items()}
    data.beliefs += len(state.beliefs)
    data.unmatched_beliefs += len(state.beliefs) - len(matches)
    data.merged_beliefs += sum(b.merged for b in state.beliefs)
    for name, X in layout.poses.items():
        spec = scenario.object(name)
        kind = scenario.kinds[spec.kind]
        ideal = polygon_shape(footprint_polygon(kind, X))
        belief = state.belief(by_object[name]) if name in by_object else None
        support = layout.supports[name]
        base = scenario.shelf.height if support == "shelf" else 0.0
        data.objects.append(
            ObjectRecord(
                scene=scene,
                name=name,
                kind=spec.kind,
                colour=spec.colour,
                support=support,
                visible_share=shares[name].share if name in shares else 0.0,
                in_view=shares[name].in_view if name in shares else False,
                contact=contacts.get(name, ""),
                true_xy=(float(X[0, 3]), float(X[1, 3])),
                true_shelf_xy=tuple(float(v) for v in layout.shelf.to_shelf(np.asarray(X)[:2, 3])),
                true_width=ideal.width,
                true_height=ideal.height,
                true_area=ideal.area,
                hue_bin=int(opencv_hue(scenario.colours[spec.colour]) * hue_bins // 180) % hue_bins,
                values=None if belief is None else {k: v.tolist() for k, v in belief.values.items()},
                merged=False if belief is None else belief.merged,
                top_height=None if belief is None else belief.top_height,
                true_top_height=base + float(kind.size[2]),
            )
        )
    return matches


def _record_shelf(data: EvaluationData, state: WorldState, truth: ShelfPose) -> None:
    if "shelf" not in state.landmarks:
        return
    x, y, yaw = state.landmarks["shelf"]
    data.shelf_errors.append(
        (math.hypot(x - truth.x, y - truth.y), abs(math.remainder(yaw - truth.yaw, 2.0 * math.pi)))
    )


def _record_unmoved(
    data: EvaluationData,
    world: World,
    context: Context,
    layout: Layout,
    contacts: dict[str, str],
    shares: dict[str, Visibility],
    perceiver: Perceiver,
    state: WorldState,
    matches: dict[str, str],
    rng: np.random.Generator,
    sensor: "CameraNoise",
    noise_rng: np.random.Generator,
) -> None:
    """Take one object away, perceive again, and record how the others' percepts moved
    (of the objects wholly visible and clear of the rest: one touching or hidden by the
    removed one rightly changes)."""
    names = list(layout.poses)
    if len(names) < 2:
        return
    removed = names[int(rng.integers(len(names)))]
    rest = Layout(
        layout.shelf,
        {n: X for n, X in layout.poses.items() if n != removed},
        {n: s for n, s in layout.supports.items() if n != removed},
    )
    world.apply_layout(context, rest)
    rgb, depth = sensor.apply(*world.render(context), noise_rng)
    after = perceiver.perceive(rgb, depth)
    truths = {name: np.asarray(X)[:2, 3] for name, X in rest.poses.items()}
    after_matches = {name: belief_id for belief_id, name in match_beliefs(after.beliefs, truths).items()}
    for belief_id, name in matches.items():
        if name == removed or name not in after_matches or name in contacts:
            continue
        if name not in shares or shares[name].share < FULLY_VISIBLE_SHARE:
            continue
        before, later = state.belief(belief_id), after.belief(after_matches[name])
        for percept, value in before.values.items():
            if percept in later.values:
                delta = float(np.linalg.norm(later.values[percept] - value))
                data.unmoved_deltas.setdefault(percept, []).append(delta)
                data.unmoved_records.append((name, percept, delta))
    world.apply_layout(context, layout)


def _quantiles(values: list[float] | npt.NDArray[np.float64]) -> dict[str, float | None]:
    arr = np.asarray(values, dtype=np.float64)
    if arr.size == 0:
        return {"median": None, "p95": None, "p99": None, "max": None}
    return {
        "median": float(np.median(arr)),
        "p95": float(np.percentile(arr, 95)),
        "p99": float(np.percentile(arr, 99)),
        "max": float(arr.max()),
    }


def _rate(hits: int, total: int) -> float | None:
    return None if total == 0 else hits / total


def percept_noise(data: EvaluationData, percepts: PerceptSet = BASE_PERCEPTS) -> dict[str, dict[str, Any]]:
    """Each percept's measured noise, next to its threshold eps, over the objects wholly
    visible (`FULLY_VISIBLE_SHARE`) and clear of the others and of the shelf: a neighbour
    or the shelf's edge cutting a footprint is no sensor noise.

    - Appearance percepts (width, height, corners, area, hue) should not change when an
      object moves: their noise is the distribution of ||v_i - v_j|| over pairs of
      observations of the same object in different scenes (other poses), and the pooled
      within-object standard deviation.
    - Locations change when an object moves; their noise is the error against the truth
      (an unmoved object's two observations differ by at most about twice that).
    - For every percept, `unmoved` is ||v(after) - v(before)|| for objects that stayed put
      while another was taken away.

    The recommendation is the smallest round value above 1.5 times the largest noise seen
    (pairs, unmoved frames, or twice the location error's 99th percentile). The corner
    count is a whole number compared with ||dv|| > eps: its recommendation is the largest
    change seen (at least 1), so that noise never counts as a change.
    """
    found = [r for r in data.objects if r.found and r.visibility_bin == "100%" and not r.merged and not r.contact]
    kind_of = {r.name: r.kind for r in data.objects}
    out: dict[str, dict[str, Any]] = {}
    for name in percepts:
        entry: dict[str, Any] = {"eps": percepts[name].eps, "unmoved": _quantiles(data.unmoved_deltas.get(name, []))}
        unmoved_by_kind: dict[str, float] = {}
        for obj, percept, delta in data.unmoved_records:
            if percept == name:
                kind = kind_of.get(obj, "?")
                unmoved_by_kind[kind] = max(unmoved_by_kind.get(kind, 0.0), delta)
        entry["unmoved_max_by_kind"] = dict(sorted(unmoved_by_kind.items()))
        if name in ("location", "shelf_location"):
            truth = "true_xy" if name == "location" else "true_shelf_xy"
            errors = [float(np.hypot(*(np.asarray(r.values[name]) - getattr(r, truth)))) for r in found if name in r.values]
            entry["error"] = _quantiles(errors)
            largest = 2.0 * (entry["error"]["p99"] or 0.0)
        else:
            groups: dict[str, list[FloatArray]] = {}
            for r in found:
                if name in r.values:
                    groups.setdefault(r.name, []).append(np.asarray(r.values[name], dtype=np.float64))
            deltas, squares, count = [], 0.0, 0
            by_kind: dict[str, float] = {}
            for obj, values in groups.items():
                V = np.array(values)
                squares += float(np.sum((V - V.mean(axis=0)) ** 2))
                count += max(len(V) - 1, 0)
                for i, j in itertools.combinations(range(len(V)), 2):
                    deltas.append(float(np.linalg.norm(V[i] - V[j])))
                    by_kind[kind_of[obj]] = max(by_kind.get(kind_of[obj], 0.0), deltas[-1])
            entry["std"] = math.sqrt(squares / count) if count else None
            entry["pair_delta"] = _quantiles(deltas)
            entry["pair_delta_max_by_kind"] = dict(sorted(by_kind.items()))
            largest = entry["pair_delta"]["max"] or 0.0
        largest = max(largest, entry["unmoved"]["max"] or 0.0)
        if name == "corners":
            entry["recommended_eps"] = max(1.0, float(math.ceil(largest - 1e-9)))
        else:
            entry["recommended_eps"] = _round_up(1.5 * largest, percepts[name].eps) if largest > 0 else None
        out[name] = entry
    return out


def _round_up(value: float, reference: float) -> float:
    """`value` rounded up to one significant step of the reference's scale (so 0.0061 with
    a reference of 0.008 gives 0.007)."""
    step = 10.0 ** math.floor(math.log10(reference))
    return round(math.ceil(value / step - 1e-9) * step, 10)


def summarise(
    data: EvaluationData,
    *,
    scenes: int,
    seed: int,
    scenario: Scenario,
    calibration: Calibration,
    percepts: PerceptSet = BASE_PERCEPTS,
) -> dict[str, Any]:
    """The report's figures (JSON types only).

    `recall_all` counts every object in view, however little of it shows; `by_visibility`
    the same by visible share (`VISIBILITY_BINS`); `recall` only the objects at least
    `VISIBLE_SHARE` visible. Matching is one-to-one, so a blob of two touching objects is
    one hit and one miss. `precision` counts the beliefs that match some object. The
    errors, corner counts and hue peaks are over the hits of every visibility, except
    beliefs flagged merged (perception says their percepts are no one object's; the
    executor and the recorder do not use them).
    frame_ms_median is the median over frames of the pipeline's best of `TIMING_RUNS` runs
    on the frame; frame_ms_first_run_median that of the first run alone;
    frame_cpu_ms_median the processor time of the process during the best run (all its
    threads), which does not grow when other processes keep the processors busy.
    """
    in_view = [r for r in data.objects if r.in_view]
    visible = [r for r in in_view if r.visible]
    hits = [r for r in in_view if r.found]
    found = [r for r in hits if not r.merged]
    location = [r.location_error() for r in found]
    size = [r.size_error() for r in found]
    teabags = [r for r in found if r.kind == "teabag"]
    hue_ok = [int(np.argmax(r.values["hue"])) == r.hue_bin for r in found if "hue" in r.values]
    by_visibility = {name: _group([r for r in in_view if r.visibility_bin == name]) for name in VISIBILITY_BINS}
    by_situation = {name: _group([r for r in in_view if r.situation == name]) for name in SITUATIONS}
    kinds = {}
    for kind in sorted({r.kind for r in data.objects}):
        of_kind = [r for r in found if r.kind == kind]
        if not of_kind:
            continue
        corners = [int(round(r.values["corners"][0])) for r in of_kind]
        kinds[kind] = {
            "found": sum(r.kind == kind for r in hits),
            "in_view": sum(r.kind == kind for r in in_view),
            "location_error_median_m": float(np.median([r.location_error() for r in of_kind])),
            "width_bias_m": float(np.mean([r.values["width"][0] - r.true_width for r in of_kind])),
            "height_bias_m": float(np.mean([r.values["height"][0] - r.true_height for r in of_kind])),
            "area_bias_m2": float(np.mean([r.values["area"][0] - r.true_area for r in of_kind])),
            "corners": {str(c): corners.count(c) for c in sorted(set(corners))},
            "top_height_error_median_m": float(
                np.median([abs(r.top_height - r.true_top_height) for r in of_kind if r.top_height is not None])
            ),
        }
    shelf = np.array(data.shelf_errors) if data.shelf_errors else np.zeros((0, 2))
    summary = {
        "scenario": scenario.name,
        "seed": seed,
        "scenes": scenes,
        "objects": len(data.objects),
        "objects_in_view": len(in_view),
        "objects_visible": len(visible),
        "beliefs": data.beliefs,
        "recall_all": _rate(len(hits), len(in_view)),
        "by_visibility": by_visibility,
        "by_situation": by_situation,
        "recall": _rate(sum(r.found for r in visible), len(visible)),
        "precision": _rate(data.beliefs - data.unmatched_beliefs, data.beliefs),
        "merged_beliefs": data.merged_beliefs,
        "location_error_median_m": _quantiles(location)["median"],
        "location_error_p95_m": _quantiles(location)["p95"],
        "location_error_max_m": _quantiles(location)["max"],
        "size_error_median_m": _quantiles(size)["median"],
        "size_error_p95_m": _quantiles(size)["p95"],
        "teabag_four_corners_rate": _rate(sum(int(round(r.values["corners"][0])) == 4 for r in teabags), len(teabags)),
        "hue_peak_accuracy": _rate(sum(hue_ok), len(hue_ok)),
        "frame_ms_median": float(np.median(data.frame_ms)),
        "frame_ms_p95": float(np.percentile(data.frame_ms, 95)),
        "frame_ms_first_run_median": float(np.median(data.frame_ms_first)),
        "frame_ms_first_run_p95": float(np.percentile(data.frame_ms_first, 95)),
        "frame_cpu_ms_median": float(np.median(data.frame_cpu_ms)),
        "shelf_scenes_found": int(len(shelf)),
        "shelf_position_error_median_m": float(np.median(shelf[:, 0])) if len(shelf) else None,
        "shelf_yaw_error_median_deg": float(np.degrees(np.median(shelf[:, 1]))) if len(shelf) else None,
        "kinds": kinds,
        "noise": percept_noise(data, percepts),
        "calibration_rms_m": calibration.reprojection_rms_m,
        "issues": data.issues[:50],
        "issues_total": len(data.issues),
    }
    summary["targets"] = targets(summary)
    return summary


def _group(records: list[ObjectRecord]) -> dict[str, Any]:
    """Recall, merged hits and location errors of some objects."""
    errors = [r.location_error() for r in records if r.found and not r.merged]
    return {
        "objects": len(records),
        "found": sum(r.found for r in records),
        "merged": sum(r.found and r.merged for r in records),
        "recall": _rate(sum(r.found for r in records), len(records)),
        "location_error_median_m": _quantiles(errors)["median"],
        "location_error_p95_m": _quantiles(errors)["p95"],
    }


# The acceptance figures (docs/design.md §3): (key, comparison, bound).
TARGETS = (
    ("recall_all", ">=", 0.97),
    ("precision", ">=", 0.98),
    ("location_error_median_m", "<=", 0.005),
    ("location_error_p95_m", "<=", 0.015),
    ("teabag_four_corners_rate", ">=", 0.95),
    ("hue_peak_accuracy", ">=", 0.99),
    ("frame_ms_median", "<=", 15.0),
)


def targets(summary: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """Each acceptance figure, its bound and whether it is met."""
    out = {}
    for key, op, bound in TARGETS:
        value = summary.get(key)
        met = value is not None and (value >= bound if op == ">=" else value <= bound)
        out[key] = {"value": value, "bound": f"{op} {bound}", "met": bool(met)}
    return out
