"""`make bench`: timing of the whole chain, each figure a median over repeated runs.

Run on demand (not part of the tests): `make bench` or `python -m executor.experiments.bench`.
Writes bench.json (or --out) and prints a table.

Sections (`--only NAME`, repeatable):

- learning: learning one task from 40 synthetic demonstrations, and learning curves.
- perception: one overhead frame of the default scenario rendered and perceived.
- ik: one key pose (pre-grasp, grasp, lift, pre-place) of the perceived objects of seeded
  layouts, by `PlanningScene.solve_ik` as the executor calls it.
- path: one path query of those key poses (home -> pre-grasp with the object to grasp as an
  obstacle; lift -> pre-place holding it) by `plan_path` (straight edge, else OMPL's
  RRTConnect and shortcuts).
- timing: ruckig's timing of one of those paths (`time_path`, 5 ms samples).
- sim: simulated seconds per wall second at the execution time step, from the executions.
- pick_and_place: one execution of T1 (a marker onto the shelf) with its taught goal on a
  seeded layout with one marker: its wall time and planning time.
- planning: per task of T1-T5, the planning of the first pick-and-place (grasp, arm,
  placement, paths, timing, checks; planned, not run) in the scenes `grounded evaluate`
  draws (seeds 0, 1, ...), with the goal it teaches by default (seed 0, the sources'
  concepts).
- planners: the same path queries planned by the product's planner and by Drake's
  KinematicTrajectoryOptimization (executor.motion.trajopt): success, time, and the least
  clearance on a dense check of each path.

Figures are medians; the machine's other work makes them noisy (about ±30 %), so a change
is measured against the code before it in one run: `--baseline REV` runs the same sections
on git revision REV (checked out in a temporary worktree, sharing this checkout's dataset
cache) right before this code's, and prints the two side by side.
"""

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from executor.experiments.bench_workload import PLANNING_TASKS, Bench, Query, timed
from perception.files import write_json_atomic


def median_seconds(fn: Callable[[], object], *, repeats: int, warmup: int = 1) -> float:
    """Median wall time of `fn` over `repeats` runs, after `warmup` untimed runs."""
    for _ in range(warmup):
        fn()
    return statistics.median(timed(fn)[1] for _ in range(repeats))


def _median(values: list[float]) -> float:
    return statistics.median(values) if values else math.nan


def _rate(hits: int, total: int) -> float:
    return hits / total if total else math.nan


def bench_learning(bench: Bench) -> dict[str, float]:
    """Learning one task from 40 demonstrations (7 base percepts, hue 16-D), with and without
    a library, and a 20-ordering learning curve over 40 demonstrations."""
    from learning import ConceptLibrary, GoalLearner, analyse_demonstrations, learning_curve
    from learning.synthetic import make_demonstrations

    repeats = bench.repeats
    library = ConceptLibrary()
    for task in ("T1", "T2"):
        GoalLearner().fit(make_demonstrations(task, seed=1)).ground(library)
    demos = make_demonstrations("T5", seed=2)
    assert len(demos) == 40
    analyses = analyse_demonstrations(demos)
    return {
        "learn_40_demos_ms": 1e3 * median_seconds(lambda: GoalLearner().fit(demos), repeats=repeats * 10),
        "learn_40_demos_with_library_ms": 1e3
        * median_seconds(lambda: GoalLearner(library=library).fit(demos), repeats=repeats * 10),
        "learn_40_analysed_demos_ms": 1e3 * median_seconds(lambda: GoalLearner().fit(analyses), repeats=repeats * 10),
        "learning_curve_20_orderings_40_demos_s": median_seconds(
            lambda: learning_curve(analyses, orderings=20), repeats=repeats
        ),
        "learning_curve_20_orderings_40_demos_with_library_s": median_seconds(
            lambda: learning_curve(analyses, library=library, orderings=20), repeats=repeats
        ),
    }


def bench_perception(bench: Bench) -> dict[str, float]:
    """One overhead frame (640 x 480 RGB-D) of each seeded layout: rendered (the layout
    re-applied before each render, so that it is not a cached image) and perceived."""
    render, perceive, cpu, beliefs = [], [], [], []
    for scene in bench.scenes:
        context, perceiver = scene["context"], scene["perceiver"]
        rgb, depth = scene["frame"]
        for _ in range(bench.repeats):
            bench.world.apply_layout(context, scene["layout"])
            render.append(timed(lambda: bench.world.render(context))[1])
            cpu0 = time.process_time()
            state, seconds = timed(lambda: perceiver.perceive(rgb, depth))
            cpu.append(time.process_time() - cpu0)
            perceive.append(seconds)
        beliefs.append(len(state.beliefs))
    return {
        "frames": len(bench.scenes),
        "render_frame_ms": 1e3 * _median(render),
        "perceive_frame_ms": 1e3 * _median(perceive),
        "perceive_frame_cpu_ms": 1e3 * _median(cpu),
        "beliefs_per_frame": _median(beliefs),
    }


def bench_ik(bench: Bench) -> dict[str, float]:
    """Key poses of the perceived objects (pre-grasp from home with random restarts; grasp
    and lift from the previous pose; pre-place with one restart)."""
    bench.path_queries  # solves the key poses
    every = [t for times in bench.ik_times.values() for t in times]
    out = {
        "key_poses": len(bench.ik_outcomes),
        "solved_rate": _rate(sum(bench.ik_outcomes), len(bench.ik_outcomes)),
        "key_pose_ms": 1e3 * _median(every),
    }
    for kind in ("pregrasp", "grasp", "lift", "preplace"):
        out[f"{kind}_ms"] = 1e3 * _median(bench.ik_times.get(kind, []))
    return out


def bench_path(bench: Bench) -> dict[str, float]:
    """Each query planned `repeats` times; "search" queries are those whose straight edge
    collides (RRTConnect + shortcuts)."""
    from executor.motion.planning import PlanningError

    every, search, waypoints = [], [], []
    solved = runs = straight = 0
    for query in bench.path_queries:
        for k in range(bench.repeats):
            runs += 1
            try:
                path, seconds = timed(lambda: bench.plan(query))
            except PlanningError:
                continue
            solved += 1
            every.append(seconds)
            if len(path) > 2:
                search.append(seconds)
            elif k == 0:
                straight += 1
            waypoints.append(len(path))
    return {
        "queries": len(bench.path_queries),
        "straight_share": _rate(straight, len(bench.path_queries)),
        "success_rate": _rate(solved, runs),
        "query_ms": 1e3 * _median(every),
        "search_query_ms": 1e3 * _median(search),
        "search_query_max_ms": 1e3 * max(search, default=math.nan),
        "waypoints": _median(waypoints),
    }


def bench_timing(bench: Bench) -> dict[str, float]:
    """Ruckig's rest-to-rest timing of each planned path at the transit speed, sampled
    every 5 ms (`time_path`), as `plan_motion` times a move."""
    from executor.motion.timing import time_path

    seconds, per_edge, durations = [], [], []
    for query, path in bench.paths:
        limits = bench.scene.limits(query.arm, bench.params.motion.transit_speed)
        for _ in range(bench.repeats):
            timed_path, s = timed(lambda: time_path(path, limits, dt=bench.params.motion.sample_dt))
            seconds.append(s)
            per_edge.append(s / (len(path) - 1))
        durations.append(timed_path.duration)
    return {
        "trajectories": len(bench.paths),
        "trajectory_ms": 1e3 * _median(seconds),
        "edge_ms": 1e3 * _median(per_edge),
        "trajectory_duration_s": _median(durations),
    }


def bench_sim(bench: Bench) -> dict[str, float]:
    """Simulated seconds per wall second spent simulating, in the pick-and-place runs."""
    reports = bench.executions
    return {
        "time_step_s": float(bench.world.plant.time_step()),
        "realtime_factor": _median([r.timing.realtime_factor for r in reports]),
        "simulated_s": _median([r.timing.simulated_s for r in reports]),
        "simulation_wall_s": _median([r.timing.simulation_wall_s for r in reports]),
    }


def bench_pick_and_place(bench: Bench) -> dict[str, float]:
    """Executions of T1 on layouts with one marker: the wall time of the whole execution
    (perceive, plan, simulate, verify) of those whose marker was placed, and the planning
    time of each pick-and-place attempt."""
    reports = bench.executions
    done = [r for r in reports if r.objects and all(o.stage == "done" for o in r.objects)]
    planning = [t for r in reports for o in r.objects for t in o.planning_s]
    return {
        "runs": len(reports),
        "success_rate": _rate(len(done), len(reports)),
        "wall_s": _median([r.timing.wall_s for r in done]),
        "planning_s": _median(planning),
    }


def bench_planning(bench: Bench) -> dict[str, float]:
    """Per task, the median planning time of the first pick-and-place of each scene (those
    planned), and the share of scenes whose first object could be planned."""
    figures: dict[str, float] = {}
    for task in PLANNING_TASKS:
        seconds = bench.first_plans(task)
        planned = [s for s in seconds if s is not None]
        figures[f"{task}_planning_s"] = _median(planned)
        figures[f"{task}_planned_rate"] = _rate(len(planned), len(seconds))
    return figures


def bench_planners(bench: Bench) -> dict[str, float]:
    """The first `queries` path queries, each planned `repeats` times by the product's
    planner (OMPL RRTConnect + shortcuts, after the straight edge; randomised) and once by
    KTO (straight-line seed, SNOPT; deterministic, and up to seconds a query).

    A run is solved when the planner returns a path, and succeeds when that path passes the
    checker's dense check (collision-free with its 3 mm padding at joint steps of 1 cm).
    Clearance: the least geometric distance of the moving arm (and a held object) on that
    dense check, in mm, over every returned path. Times are per run, solved or not.
    "search" figures are over the queries whose straight edge collides; path length (rad)
    over the queries both planners succeeded on.
    """
    from executor.motion.planning import PlanningError, densify, edge_is_free
    from executor.motion.trajopt import KtoParams, path_clearance, plan_kto

    scene = bench.scene
    queries = bench.path_queries[: bench.queries]
    step = bench.params.motion.dense_step
    kto = bench.kto if bench.kto is not None else KtoParams()
    runs: list[dict[str, Any]] = []

    def record(planner: str, k: int, query: Query, path: np.ndarray | None, seconds: float, search: bool) -> None:
        run: dict[str, Any] = {"planner": planner, "query": k, "search": search, "seconds": seconds,
                               "solved": path is not None, "ok": False}
        if path is not None:
            dense = densify(path, step=step)[0]
            run["ok"] = bool(np.all(scene.arm_batch_validity(query.arm, query.q_base)(dense)))
            run["clearance"] = path_clearance(scene, query.arm, query.q_base, path, step=step)
            run["length"] = float(np.sum(np.linalg.norm(np.diff(path[:, :7], axis=0), axis=1)))
        runs.append(run)

    searches = 0
    for k, query in enumerate(queries):
        search = not edge_is_free(query.start[:7], query.goal[:7], bench.validity(query),
                                  step=bench.params.motion.planner.edge_step / 2)
        searches += search
        for _ in range(bench.repeats):
            t0 = time.perf_counter()
            try:
                path = bench.plan(query)
            except PlanningError as err:
                path = None
                print(f"bench: OMPL failed on query {k}: {err}", file=sys.stderr)
            record("ompl", k, query, path, time.perf_counter() - t0, search)
        bench.validity(query)  # the query's scene state, for the optimiser
        velocity = scene.limits(query.arm, bench.params.motion.transit_speed).velocity
        result = plan_kto(scene, query.arm, query.q_base, query.start, query.goal, velocity=velocity, params=kto)
        record("kto", k, query, result.path, result.solve_s, search)
    both = set.intersection(*({r["query"] for r in runs if r["planner"] == p and r["ok"]} for p in ("ompl", "kto")))
    out: dict[str, float] = {"queries": len(queries), "search_queries": searches, "queries_both_succeeded": len(both)}
    for planner in ("ompl", "kto"):
        mine = [r for r in runs if r["planner"] == planner]
        search = [r for r in mine if r["search"]]
        clearance = [r["clearance"] for r in mine if r["solved"]]
        out[f"{planner}_solved_rate"] = _rate(sum(r["solved"] for r in mine), len(mine))
        out[f"{planner}_success_rate"] = _rate(sum(r["ok"] for r in mine), len(mine))
        out[f"{planner}_search_success_rate"] = _rate(sum(r["ok"] for r in search), len(search))
        out[f"{planner}_median_ms"] = 1e3 * _median([r["seconds"] for r in mine])
        out[f"{planner}_search_median_ms"] = 1e3 * _median([r["seconds"] for r in search])
        out[f"{planner}_worst_ms"] = 1e3 * max((r["seconds"] for r in mine), default=math.nan)
        out[f"{planner}_min_clearance_mm"] = 1e3 * min(clearance, default=math.nan)
        out[f"{planner}_median_clearance_mm"] = 1e3 * _median(clearance)
        out[f"{planner}_median_length_rad"] = _median([r["length"] for r in mine if r["ok"] and r["query"] in both])
    return out


SECTIONS: dict[str, Callable[[Bench], dict[str, float]]] = {
    "learning": bench_learning,
    "perception": bench_perception,
    "ik": bench_ik,
    "path": bench_path,
    "timing": bench_timing,
    "sim": bench_sim,
    "pick_and_place": bench_pick_and_place,
    "planning": bench_planning,
    "planners": bench_planners,
}


def format_table(results: dict[str, dict[str, float]]) -> str:
    """The figures as a text table, one block per section; the planners side by side."""
    lines = []
    keys = [k for section in results.values() for k in section]
    width = max((len(k) for k in keys), default=10)
    for name, figures in results.items():
        lines.append(f"\n{name} (medians)")
        if name == "planners":
            shared = {k: v for k, v in figures.items() if not k.startswith(("ompl_", "kto_"))}
            for key, value in shared.items():
                lines.append(f"  {key:<{width}}  {value:10.4g}")
            lines.append(f"  {'':<{width}}  {'OMPL':>10}  {'KTO':>10}")
            for key in [k[len("ompl_"):] for k in figures if k.startswith("ompl_")]:
                ompl, kto = figures[f"ompl_{key}"], figures.get(f"kto_{key}", math.nan)
                lines.append(f"  {key:<{width}}  {ompl:10.4g}  {kto:10.4g}")
            continue
        for key, value in figures.items():
            lines.append(f"  {key:<{width}}  {value:10.4g}")
    return "\n".join(lines)


def format_comparison(before: dict[str, dict[str, float]], after: dict[str, dict[str, float]], rev: str) -> str:
    """Each figure of both runs side by side, with after / before."""
    keys = [k for section in after.values() for k in section]
    width = max((len(k) for k in keys), default=10)
    lines = []
    for name, figures in after.items():
        lines.append(f"\n{name} (medians)")
        lines.append(f"  {'':<{width}}  {rev[:10]:>10}  {'this code':>10}  {'ratio':>6}")
        for key, value in figures.items():
            old = before.get(name, {}).get(key)
            old = math.nan if old is None else float(old)
            ratio = value / old if old and math.isfinite(old) and math.isfinite(value) else math.nan
            lines.append(f"  {key:<{width}}  {old:10.4g}  {value:10.4g}  {ratio:6.2f}")
    return "\n".join(lines)


def run_baseline(rev: str, argv: list[str]) -> tuple[str, dict[str, dict[str, float]]]:
    """The bench of git revision `rev` with the arguments `argv` (no --out, no
    --baseline): its full commit id and its figures.

    Raises:
        SystemExit: `rev` is not a commit of this checkout, or its bench failed.
    """
    from executor import PROJECT_ROOT
    from executor.teaching.recording import DEFAULT_CACHE

    found = subprocess.run(["git", "-C", str(PROJECT_ROOT), "rev-parse", "--verify", "--quiet", f"{rev}^{{commit}}"],
                           capture_output=True, text=True)
    if found.returncode != 0:
        raise SystemExit(f"--baseline {rev!r}: not a commit of {PROJECT_ROOT} (give a branch, tag or commit id, "
                         "e.g. --baseline main or --baseline HEAD~1)")
    commit = found.stdout.strip()
    with tempfile.TemporaryDirectory(prefix="bench-baseline-") as tmp:
        tree = Path(tmp) / "tree"
        subprocess.run(["git", "-C", str(PROJECT_ROOT), "worktree", "add", "--detach", "--quiet", str(tree), commit],
                       check=True, capture_output=True)
        try:
            out = Path(tmp) / "bench.json"
            env = {**os.environ, "PYTHONPATH": str(tree), "GROUNDED_CACHE": str(DEFAULT_CACHE)}
            print(f"bench: the baseline {commit[:10]} first ...", file=sys.stderr, flush=True)
            done = subprocess.run([sys.executable, "-m", "executor.experiments.bench", *argv, "--out", str(out)],
                                  cwd=tree, env=env, stdout=subprocess.DEVNULL)
            if done.returncode != 0 or not out.is_file():
                raise SystemExit(f"--baseline {rev!r}: its bench exited with {done.returncode} (see above)")
            return commit, json.loads(out.read_text())
        finally:
            subprocess.run(["git", "-C", str(PROJECT_ROOT), "worktree", "remove", "--force", str(tree)],
                           capture_output=True)


def _finite_or_none(value: float) -> float | None:
    return float(f"{value:.5g}") if math.isfinite(value) else None


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m executor.experiments.bench", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--only", choices=list(SECTIONS), action="append", help="run only these sections")
    parser.add_argument("--repeats", type=int, default=5, help="timed runs per figure (default 5)")
    parser.add_argument("--queries", type=int, default=8, help="path queries in the planner comparison (default 8)")
    parser.add_argument("--out", type=Path, default=Path("bench.json"), help="where to write the figures")
    parser.add_argument("--baseline", metavar="REV",
                        help="also run the same sections on git revision REV first, and print both side by side")
    args = parser.parse_args(argv)
    if args.repeats < 1 or args.queries < 1:
        parser.error("--repeats and --queries must be at least 1")
    baseline = None
    if args.baseline is not None:
        same = [f"--repeats={args.repeats}", f"--queries={args.queries}", *(f"--only={n}" for n in args.only or [])]
        baseline = run_baseline(args.baseline, same)
    bench = Bench(repeats=args.repeats, queries=args.queries)
    results: dict[str, dict[str, float]] = {}
    for name in args.only or list(SECTIONS):
        print(f"bench: {name} ...", file=sys.stderr, flush=True)
        start = time.perf_counter()
        results[name] = SECTIONS[name](bench)
        print(f"bench: {name} took {time.perf_counter() - start:.1f} s", file=sys.stderr, flush=True)
    print(format_table(results) if baseline is None else format_comparison(baseline[1], results, baseline[0]))
    # A figure with nothing to measure (no successful run, say) is NaN here and null in JSON.
    document: dict[str, Any] = {name: {k: _finite_or_none(v) for k, v in figures.items()}
                                for name, figures in results.items()}
    if baseline is not None:
        document["baseline"] = {"commit": baseline[0], **baseline[1]}
    write_json_atomic(args.out, document)
    print(f"\nwrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
