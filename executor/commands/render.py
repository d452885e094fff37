"""`grounded render`: the overhead camera's view of a random layout of a scenario."""

import argparse


def register(subparsers: argparse._SubParsersAction) -> None:
    from executor.commands import options

    parser = subparsers.add_parser(
        "render",
        help="render the overhead colour and depth images of a random layout",
        description=(
            "Draw a seeded random layout of the scenario (optionally one prepared for a task: some "
            "qualifying objects already in the target region, at least one not yet), let the objects "
            "settle, and write the overhead camera's colour image, its depth and the layout."
        ),
        epilog=(
            "writes DIR/overhead.png, DIR/depth.png (depth for people: near = bright), DIR/depth.npy "
            "(float32 metres, z in the camera frame) and DIR/layout.json\n"
            "example: grounded render --seed 3 --task T2 --out runs/render"
        ),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "--scenario", default=None, metavar="FILE", help="scenario YAML (default: scenarios/default.scenario.yaml)"
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of the random layout (default 0)")
    parser.add_argument("--task", default=None, help="prepare the layout for this task (e.g. T1)")
    options.add_out(parser, help_text="folder to write the images into")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    import io

    import cv2
    import numpy as np

    from executor.commands.usage import UserError
    from executor.world.layout import LayoutError, sample_layout
    from executor.commands.run_folder import claim_out
    from executor.world.scenario import load_scenario
    from executor.world.diagram import build_world
    from perception.files import write_bytes_atomic, write_json_atomic

    scenario = load_scenario(args.scenario)
    if args.task is not None and args.task not in scenario.tasks:
        raise UserError(f"unknown task {args.task!r}; the scenario's tasks are {', '.join(sorted(scenario.tasks))}")
    try:
        layout = sample_layout(scenario, np.random.default_rng(args.seed), task=args.task)
    except LayoutError as err:
        raise UserError(str(err)) from None
    world = build_world(scenario)
    context = world.create_context()
    world.apply_layout(context, layout)
    settle = world.settle(world.make_simulator(context), max_time=1.0)
    rgb, depth = world.render(context)

    out = claim_out(args)
    paths = {}
    png = _encode_png(cv2, cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    paths["overhead"] = write_bytes_atomic(out / "overhead.png", png)
    finite = np.isfinite(depth)
    near, far = (float(depth[finite].min()), float(depth[finite].max())) if finite.any() else (0.0, 1.0)
    shade = np.zeros(depth.shape, dtype=np.uint8)
    shade[finite] = np.round(255 * (far - depth[finite]) / max(far - near, 1e-6)).astype(np.uint8)
    paths["depth"] = write_bytes_atomic(out / "depth.png", _encode_png(cv2, shade))
    buffer = io.BytesIO()
    np.save(buffer, depth)
    paths["depth_npy"] = write_bytes_atomic(out / "depth.npy", buffer.getvalue())
    document = {
        "scenario": scenario.source_path,
        "seed": args.seed,
        "task": args.task,
        "settled": settle.settled,
        "camera": world.camera_model().to_json(),
        "layout": layout.to_json(),
        "object_poses": {name: X.GetAsMatrix4().tolist() for name, X in world.object_poses(context).items()},
    }
    paths["layout"] = write_json_atomic(out / "layout.json", document)
    for path in paths.values():
        print(path)
    return 0


def _encode_png(cv2, image) -> bytes:  # noqa: ANN001 (cv2 is imported lazily by run)
    ok, data = cv2.imencode(".png", image)
    if not ok:
        raise RuntimeError("OpenCV could not encode the image as PNG")
    return data.tobytes()
