"""`grounded replay`: open an execution's recording."""

import argparse


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "replay",
        help="show where an execution's replay is, serve it on localhost, or re-run it live in Meshcat",
        description=(
            "An execution folder (from 'grounded execute' or 'grounded demo') holds replay.html, a "
            "self-contained recording that any browser opens. This command tells where it is; with "
            "--serve it serves the folder on localhost (for a browser on another machine, through an "
            "SSH tunnel); with --live it re-runs the execution from report.json (the same seed gives "
            "the same execution) in Drake's Meshcat, which you can watch and pause at the printed URL."
        ),
        epilog=(
            "examples:\n"
            "  grounded replay runs/demo\n"
            "  grounded replay runs/demo --serve --port 8008\n"
            "  grounded replay runs/demo --live"
        ),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("dir", metavar="DIR", help="the execution's folder")
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument("--serve", action="store_true", help="serve DIR over HTTP on localhost")
    mode.add_argument("--live", action="store_true", help="re-run the execution in a live Meshcat")
    parser.add_argument("--port", type=int, default=8008, help="port for --serve (default 8008)")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    import json
    from pathlib import Path

    from executor.commands.usage import UserError

    folder = Path(args.dir)
    replay = folder / "replay.html"
    report = folder / "report.json"
    if not folder.is_dir():
        raise UserError(f"no such folder {folder}; give the folder 'grounded execute --out' or 'grounded demo' wrote")
    if not args.live:
        if not replay.is_file():
            raise UserError(f"{folder} holds no replay.html; run 'grounded execute --out {folder}' first")
        if not args.serve:
            print(f"replay: {replay.resolve()}")
            print(f"open it in a browser: {replay.resolve().as_uri()}")
            return 0
        return _serve(folder, args.port)
    if not report.is_file():
        raise UserError(f"{folder} holds no report.json to re-run")
    document = json.loads(report.read_text())
    goal_path = document.get("goal") or (document.get("source") or {}).get("goal")
    if not goal_path or not Path(goal_path).is_file():
        raise UserError(
            f"{report} does not name a goal file that exists (goal: {goal_path!r}); re-run it with "
            "'grounded execute --goal FILE --seed N' instead"
        )
    return _live(document, Path(goal_path))


def _serve(folder, port: int) -> int:
    import functools
    import http.server

    handler = functools.partial(http.server.SimpleHTTPRequestHandler, directory=str(folder))
    with http.server.ThreadingHTTPServer(("127.0.0.1", port), handler) as server:
        print(f"serving {folder} at http://localhost:{port}/replay.html (Ctrl-C to stop)")
        try:
            server.serve_forever()
        except KeyboardInterrupt:
            pass
    return 0


def _live(document: dict, goal_path) -> int:
    import time

    from pydrake.geometry import Meshcat

    from executor.experiments.evaluation import SCENES_WITH_ROOM, scene_layout
    from executor.execution.params import ExecutionParams
    from executor.execution.pipeline import execute_task
    from executor.world.scenario import load_scenario
    from executor.world.diagram import build_world
    from learning.goal import TaskGoal

    scenario = load_scenario(document.get("scenario"))
    goal = TaskGoal.load(goal_path)
    task, seed = document["task"], int(document["seed"])
    meshcat = Meshcat()
    world = build_world(scenario, meshcat=meshcat, time_step=document.get("time_step"))
    context = world.create_context()
    layout, _ = scene_layout(scenario, task, seed, scenes_with_room=document.get("scenes") == SCENES_WITH_ROOM)
    world.apply_layout(context, layout)
    print(f"watch at {meshcat.web_url()} ; re-running {task} with seed {seed} ...")
    time.sleep(2.0)  # time to open the page before the robot moves
    params = ExecutionParams(make_room=int(document.get("make_room", ExecutionParams().make_room)))
    report = execute_task(world, context, goal, task, seed=seed, params=params)
    for o in report.objects:
        print(f"  {(o.truth or o.id):22s} learned {o.verdict_learned:8s} true {o.verdict_true:8s} {o.stage}")
    input("done; press Enter to close Meshcat ")
    return 0
