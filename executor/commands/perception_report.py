"""`grounded perception-report`: how well perception sees the simulated scenes."""

import argparse
import sys
from pathlib import Path
from typing import Any


def register(subparsers: argparse._SubParsersAction) -> None:
    from executor.commands import options

    parser = subparsers.add_parser(
        "perception-report",
        help="measure perception against the simulator's ground truth",
        description=(
            "Render seeded random layouts with the overhead camera (half of them with an object slid "
            "against the shelf's side, half with two objects slid together), run the perception "
            "pipeline on each, match its beliefs to the objects' true poses and report recall over "
            "every object in view (by visible share and by situation), precision, location and size "
            "errors, corner counts, hue peaks, the pipeline's time per frame and each percept's noise. "
            "The pipeline gets the session's calibration and each scene's frames (with --empty-table "
            "also frames of the empty table). Writes DIR/perception.json (and the camera's "
            "calibration, DIR/calibration.json) and prints the same as a table."
        ),
        epilog="example: grounded perception-report --scenes 100 --seed 0 --out results/perception",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--scenario", type=Path, default=None, help="scenario file (default: the default scenario)")
    parser.add_argument("--scenes", type=int, default=100, help="how many random layouts (default 100)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the layouts (default 0)")
    parser.add_argument("--out", type=Path, required=True, help="folder for perception.json; a new or empty one, "
                        "unless --overwrite")
    options.add_overwrite(parser)
    parser.add_argument(
        "--rgb-noise",
        type=float,
        default=0.0,
        metavar="SIGMA",
        help="Gaussian noise added to every colour channel, 0-255 scale (default 0: the renderer's exact images)",
    )
    parser.add_argument(
        "--depth-noise", type=float, default=0.0, metavar="SIGMA", help="Gaussian noise added to depth, m (default 0)"
    )
    parser.add_argument(
        "--empty-table",
        action="store_true",
        help="give the pipeline frames of the empty table (shelf carried away, no objects), taken once for the "
        "session as at calibration (default: the calibration alone)",
    )
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from executor.commands.usage import UserError

    if args.scenes < 1:
        raise UserError(f"--scenes {args.scenes} must be at least 1")
    if args.out.exists() and not args.out.is_dir():
        raise UserError(f"--out {args.out} is a file; give a folder for perception.json")

    from executor.commands.run_folder import claim_out
    from executor.experiments.perception_eval import evaluate_perception
    from executor.world.camera import CameraNoise, calibrate, empty_table_capture
    from executor.world.diagram import build_world
    from executor.world.scenario import load_scenario
    from perception.files import write_json_atomic

    try:
        noise = CameraNoise(args.rgb_noise, args.depth_noise)
    except ValueError as err:
        raise UserError(f"--rgb-noise/--depth-noise: {err}") from None
    scenario = load_scenario(args.scenario)
    claim_out(args)
    world = build_world(scenario)

    def progress(done: int, total: int) -> None:
        if sys.stderr.isatty() or done == total or done % 10 == 0:
            print(f"\rperceived {done}/{total} scenes", end="" if done < total else "\n", file=sys.stderr, flush=True)

    empty_table = empty_table_capture(world) if args.empty_table else None
    summary, _ = evaluate_perception(
        scenario, scenes=args.scenes, seed=args.seed, world=world, noise=noise, empty_table=empty_table,
        progress=progress,
    )
    args.out.mkdir(parents=True, exist_ok=True)
    path = write_json_atomic(args.out / "perception.json", summary)
    calibrate(world).save(args.out / "calibration.json")
    print(format_table(summary))
    print(f"\nwrote {path}")
    return 0


def _fmt(value: Any, unit: str = "") -> str:
    if value is None:
        return "-"
    if unit == "%":
        return f"{100.0 * value:.1f} %"
    if unit == "mm":
        return f"{1000.0 * value:.2f} mm"
    if unit == "ms":
        return f"{value:.2f} ms"
    if unit == "cm2":
        return f"{1e4 * value:.2f} cm^2"
    return str(value)


def format_table(summary: dict[str, Any]) -> str:
    """The report's figures as aligned text tables."""
    targets = summary.get("targets", {})
    rows = [
        ("scenes", summary["scenes"], ""),
        ("objects", summary["objects"], ""),
        ("objects in view", summary["objects_in_view"], ""),
        ("beliefs", summary["beliefs"], ""),
        ("merged beliefs", summary["merged_beliefs"], ""),
        ("recall_all", summary["recall_all"], "%"),
        ("recall (>= 90 % visible)", summary["recall"], "%"),
        ("precision", summary["precision"], "%"),
        ("location_error_median_m", summary["location_error_median_m"], "mm"),
        ("location_error_p95_m", summary["location_error_p95_m"], "mm"),
        ("location_error_max_m", summary["location_error_max_m"], "mm"),
        ("size_error_median_m", summary["size_error_median_m"], "mm"),
        ("size_error_p95_m", summary["size_error_p95_m"], "mm"),
        ("teabag_four_corners_rate", summary["teabag_four_corners_rate"], "%"),
        ("hue_peak_accuracy", summary["hue_peak_accuracy"], "%"),
        ("frame_ms_median", summary["frame_ms_median"], "ms"),
        ("frame_ms_p95", summary["frame_ms_p95"], "ms"),
        ("frame_ms_first_run_median", summary["frame_ms_first_run_median"], "ms"),
        ("frame_cpu_ms_median", summary["frame_cpu_ms_median"], "ms"),
        ("shelf_position_error_median_m", summary["shelf_position_error_median_m"], "mm"),
        ("shelf_yaw_error_median_deg", summary["shelf_yaw_error_median_deg"], ""),
    ]
    lines = [
        (
            f"Perception on {summary['scenes']} scenes of scenario {summary['scenario']!r} (seed {summary['seed']}); "
            f"given besides the scene's frames: {summary.get('background', 'none')}"
        )
    ]
    noise = summary.get("camera_noise") or {}
    if noise.get("rgb_sigma") or noise.get("depth_sigma"):
        lines.append(f"camera noise: rgb sigma {noise['rgb_sigma']:g}, depth sigma {noise['depth_sigma']:g} m")
    lines.append("")
    width = max(len(name) for name, _, _ in rows)
    lines.append(f"{'figure':{width}s}  {'value':>14s}  target")
    for name, value, unit in rows:
        shown = f"{value:.2f}" if unit == "" and isinstance(value, float) else _fmt(value, unit)
        target = targets.get(name)
        mark = "" if target is None else f"{target['bound']:>8s}  {'met' if target['met'] else 'NOT MET'}"
        lines.append(f"{name:{width}s}  {shown:>14s}  {mark}")
    for title, groups in (("visible share", summary["by_visibility"]), ("situation", summary["by_situation"])):
        lines += ["", f"{title:26s} {'found':>11s} {'merged':>7s} {'recall':>8s} {'location median':>16s} {'p95':>9s}"]
        for name, g in groups.items():
            lines.append(
                f"{name:26s} {g['found']:>5d}/{g['objects']:<5d} {g['merged']:>7d} {_fmt(g['recall'], '%'):>8s} "
                f"{_fmt(g['location_error_median_m'], 'mm'):>16s} {_fmt(g['location_error_p95_m'], 'mm'):>9s}"
            )
    lines += ["", f"{'kind':12s} {'found':>9s} {'location':>10s} {'width bias':>11s} {'height bias':>12s} {'area bias':>12s}  corners"]
    for kind, k in summary["kinds"].items():
        corners = ", ".join(f"{c}: {n}" for c, n in k["corners"].items())
        lines.append(
            f"{kind:12s} {k['found']:>4d}/{k['in_view']:<4d} {_fmt(k['location_error_median_m'], 'mm'):>10s} "
            f"{_fmt(k['width_bias_m'], 'mm'):>11s} {_fmt(k['height_bias_m'], 'mm'):>12s} "
            f"{_fmt(k['area_bias_m2'], 'cm2'):>12s}  {corners}"
        )
    lines += ["", f"{'percept':15s} {'eps':>9s} {'noise (pairs p99 / error p99)':>30s} {'noise max':>11s} {'unmoved max':>12s} {'suggested eps':>14s}"]
    for name, n in summary["noise"].items():
        stats = n.get("pair_delta") or n.get("error")
        lines.append(
            f"{name:15s} {n['eps']:>9.4g} {_num(stats['p99']):>30s} {_num(stats['max']):>11s} "
            f"{_num(n['unmoved']['max']):>12s} {_num(n['recommended_eps']):>14s}"
        )
    if summary.get("issues_total"):
        lines += ["", f"issues noticed: {summary['issues_total']} (first ones in perception.json)"]
    return "\n".join(lines)


def _num(value: float | None) -> str:
    return "-" if value is None else f"{value:.4g}"
