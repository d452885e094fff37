"""`grounded execute`: a learned goal carried out by the humanoid in a new random scene."""

import argparse
from typing import Any


def register(subparsers: argparse._SubParsersAction) -> None:
    from executor.commands import options

    parser = subparsers.add_parser(
        "execute",
        help="carry out a learned goal in a random scene, grade it and write a replay",
        description=(
            "Lay out a random scene for the task, perceive it, select the objects that satisfy the "
            "goal's criteria and not yet its expectations, place each (grasp, plan, time, simulate with "
            "contact physics), perceive again and grade every object against the learned goal and the "
            "task's true predicate, the whole task counted: every object the task wants moved, selected or not. "
            "The scene is the seed's first layout, as the scenario draws it. The goal is read from --goal, or "
            "taught on the spot by the simulated teachers, with the concepts of --library, or else of the "
            "task's transfer_from tasks (T3-T5: T1 and T2), taught on the spot too (cached)."
        ),
        epilog=(
            "writes DIR/replay.html (open it in a browser) and DIR/report.json\n"
            "exit code: 0 every object the task wants moved is done and nothing else was moved as work, "
            "1 not so, 2 bad usage or input\n"
            "examples:\n"
            "  grounded execute --task T1 --goal runs/teach/goal_T1.json --seed 3 --out runs/exec\n"
            "  grounded execute --task T5 --library runs/lib.json --seed 3 --out runs/exec"
        ),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    options.add_task(parser)
    add_goal_options(parser)
    options.add_seed(parser, "the scene's layout and every choice of the execution")
    options.add_out(parser)
    options.add_scenario(parser)
    parser.add_argument("--no-replay", action="store_true", help="do not record the replay (faster)")
    parser.set_defaults(run=run)


def add_goal_options(parser: argparse.ArgumentParser) -> None:
    """--goal, --library, --no-transfer, --time-step, --scenes-with-room and --leave-others, shared with
    `grounded evaluate`."""
    from executor.commands import options
    from executor.experiments.evaluation import DEFAULT_TIME_STEP

    parser.add_argument(
        "--goal", default=None, metavar="FILE",
        help="the goal JSON to carry out (from grounded teach); default: taught now by the simulated teachers",
    )
    options.add_library(parser, help_text="concept library JSON that teaching uses when no --goal is given")
    parser.add_argument(
        "--time-step", type=float, default=DEFAULT_TIME_STEP, metavar="S",
        help=f"the physics time step in seconds (default {DEFAULT_TIME_STEP}; the scenario's is 0.002)",
    )
    parser.add_argument(
        "--scenes-with-room", action="store_true",
        help="set aside a seed's layouts whose target has no room for all the task's work (put down in thought with "
             "the executor's rules) and draw the next (default: the seed's first layout, as the scenario draws it)",
    )
    parser.add_argument(
        "--no-transfer", action="store_true",
        help="when the goal is taught now, learn it with continuous models only (default: with the concepts of "
             "the task's transfer_from tasks, taught now, or of --library)",
    )
    parser.add_argument(
        "--leave-others", action="store_true",
        help="move only the objects the goal selects (default: an object the goal does not select may be moved "
             "out of the way of one that it keeps from a free spot or a grasp; the report lists it under "
             "moved_aside)",
    )


def execution_params(args: argparse.Namespace) -> Any:
    """The execution's parameters from the command line (--leave-others)."""
    from executor.execution.params import ExecutionParams

    return ExecutionParams(make_room=0) if args.leave_others else ExecutionParams()


def require_task(scenario: Any, task: str) -> None:
    """The task must be the scenario's, and some object of the scenario must qualify for it
    (else no scene of it can be laid out, taught or executed)."""
    from executor.commands.usage import UserError
    from executor.world.tasks import qualifies

    if task not in scenario.tasks:
        raise UserError(f"unknown task {task!r}; the scenario's tasks are {', '.join(sorted(scenario.tasks))}")
    spec = scenario.tasks[task]
    if not any(qualifies(o, spec) for o in scenario.objects):
        wanted = " ".join(filter(None, ["/".join(spec.colours), "/".join(spec.kinds) or "object"]))
        raise UserError(
            f"no object of scenario {scenario.source_path or scenario.name} qualifies for {task} "
            f"({spec.description}: a {wanted}); add one under 'objects:' or change tasks.{task}.kinds "
            "or .colours"
        )


def load_goal(args: argparse.Namespace, scenario: Any) -> tuple[Any, dict[str, Any]]:
    """The goal to carry out and where it came from: --goal FILE, or taught now."""
    from executor.commands.usage import UserError
    from learning.goal import TaskGoal

    require_task(scenario, args.task)
    if not 0.0 < args.time_step <= 0.02:
        raise UserError(f"--time-step {args.time_step} must be in (0, 0.02] seconds")
    if args.goal is not None:
        goal = TaskGoal.load(args.goal)
        if goal.task != args.task:
            raise UserError(
                f"{args.goal} is a goal of {goal.task!r}, not of --task {args.task}: its true predicate would "
                "grade the wrong task; pass the matching --task or goal file"
            )
        return goal, {"goal": str(args.goal)}
    from executor.progress import progress_bar
    from executor.commands.run_folder import claim_out
    from executor.teaching.teaching import source_library, teach_task
    from learning.concepts import ConceptLibrary
    from learning.learner import NoUsableDemonstrationsError

    sources = scenario.tasks[args.task].transfer_from
    library = ConceptLibrary.load(args.library) if args.library else None
    # The --out folder is claimed before teaching, which takes a while (see executor.commands.run_folder).
    claim_out(args)
    if library is not None:
        where = str(args.library)
    elif sources and not args.no_transfer:
        with progress_bar(f"teaching {', '.join(sources)} for their concepts") as update:
            library = source_library(scenario, args.task, seed=args.seed, progress=update)
        where = f"the concepts of {', '.join(sources)}, taught now (seed {args.seed})"
    else:
        where = None
    try:
        with progress_bar(f"teaching {args.task}") as update:
            result = teach_task(args.task, scenario=scenario, seed=args.seed, library=library,
                                transfer=not args.no_transfer, progress=update)
    except NoUsableDemonstrationsError as err:
        raise UserError(str(err)) from None
    source = {"goal": "taught" if library is not None and not args.no_transfer else "taught, continuous models only",
              "library": where, "demonstrations": result.goal.n_demonstrations,
              "teachers": list(result.goal.teachers)}
    return result.goal, source


def run(args: argparse.Namespace) -> int:
    from executor.commands.usage import EXIT_OK, EXIT_PARTIAL, UserError, scenario_errors
    from executor.experiments.evaluation import run_scene
    from executor.motion.goal_reach import UnreachableGoalError
    from executor.commands.run_folder import claim_out
    from executor.world.scenario import load_scenario

    scenario = load_scenario(args.scenario)
    goal, source = load_goal(args, scenario)
    claim_out(args)
    try:
        with scenario_errors(scenario):
            scene = run_scene(
                scenario, goal, args.task, seed=args.seed, out=args.out, time_step=args.time_step,
                replay=not args.no_replay, extra={"source": source}, scenes_with_room=args.scenes_with_room,
                params=execution_params(args),
            )
    except UnreachableGoalError as err:
        raise UserError(f"{args.goal or 'the taught goal'}: {err}") from None
    report = scene.report
    if report.redrawn:
        print(f"{report.redrawn} layouts of seed {args.seed} set aside first: the target had no room for all their work")
    print("\n".join(object_table(report)))
    for m in report.moved_aside:
        done = "" if m.stage == "done" else f"  [{m.stage}] {m.reason}"
        print(f"moved aside: {m.id} {m.truth or '?'}, in the way of {m.for_id} "
              f"({'a free spot' if m.blocked == 'place' else 'a grasp'}){done}")
    for d in report.disturbed:
        print(f"disturbed: {d.name} moved {d.moved_m * 100:.1f} cm")
    t = report.timing
    print(f"planning {t.planning_s:.2f} s, simulated {t.simulated_s:.1f} s at {t.realtime_factor:.2f}x real time, "
          f"wall {t.wall_s:.1f} s")
    for path in (scene.replay_path, scene.report_path):
        if path is not None:
            print(path)
    return EXIT_OK if report.succeeded else EXIT_PARTIAL


# How an object stands to the task, in the tables: the true task wants it moved and the goal
# selected it; wants it but the goal did not select it; or the goal selected what it does not want.
ROLES = {(True, True): "work", (True, False): "missed", (False, True): "not wanted"}


def object_table(report: Any) -> list[str]:
    """Lines for people: every object of the whole task (the true work, selected or not, and
    what the goal selected), with both verdicts and the stage, then the scene's figures."""
    lines = [f"  {'object':22s} {'role':10s} {'learned':8s} {'r':>5s} {'true':8s} {'d (cm)':>7s}  stage"]
    for o in report.objects:
        margin = "-" if o.margin is None else f"{o.margin:.2f}"
        distance = "-" if o.signed_distance_m is None else f"{100 * o.signed_distance_m:+.1f}"
        stage = o.stage + (f": {o.reason}" if o.reason else "")
        name = o.truth or o.id
        role = ROLES.get((bool(o.wanted), o.selected), "-")
        lines.append(f"  {name:22s} {role:10s} {o.verdict_learned:8s} {margin:>5s} {o.verdict_true:8s} "
                     f"{distance:>7s}  {stage}")
    if report.failure is not None:
        lines.append(f"  could not start: {report.failure}")
    f = report.figures
    if f["true_work"]:
        lines.append(f"  whole task: {f['completed_true']} of the {f['true_work']} objects the task wants moved end "
                     f"in its target (completion_true {f['completion_true']:.2f}); {f['missed']} not selected by the "
                     f"goal; {f['wrong_moves']} moved that the task does not want")
    else:
        lines.append(f"  whole task: the task wanted nothing moved in this scene; {f['wrong_moves']} objects moved "
                     "that it does not want")
    return lines
