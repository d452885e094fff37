"""`grounded evaluate`: a learned goal executed on N seeded scenes, with the figures."""

import argparse


def register(subparsers: argparse._SubParsersAction) -> None:
    from executor.commands import options
    from executor.commands.execute import add_goal_options

    parser = subparsers.add_parser(
        "evaluate",
        help="execute a goal on N random scenes and measure success, disturbance and timing",
        description=(
            "Execute the goal (from --goal, or taught now by the simulated teachers, with the concepts of the "
            "task's transfer_from tasks) on N random scenes of the task, scene k the first layout of seed S + k as "
            "the scenario draws it, and write the whole task's figures: of the objects the task's true predicate "
            "wants moved (selected by the goal or not), the share that end in its true target (completion_true); "
            "those the goal did not select (missed, with the criterion that rejected each); objects moved that "
            "the task does not want (wrong_moves, wrong_move_rate); the share of the selected objects placed "
            "(success_rate_selected); other objects disturbed; learned verdicts of clearly that the truth calls "
            "almost or failed; the median planning time of a pick-and-place and the median real-time factor."
        ),
        epilog=(
            "writes DIR/evaluation.json (figures, then every scene's report)\n"
            "exit code: 0 every object the task wants moved in every scene is done and nothing else was moved as "
            "work, 1 not so (or the task wanted nothing moved in any scene), 2 bad usage or input\n"
            "example: grounded evaluate --task T2 --scenes 20 --seed 0 --out runs/eval_T2\n"
            "         grounded evaluate --task T5 --scenes 8 --workers 2 --out runs/eval_T5"
        ),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    options.add_task(parser)
    parser.add_argument("--scenes", type=int, default=20, metavar="N", help="how many scenes (default 20)")
    add_goal_options(parser)
    options.add_seed(parser, "the first scene (scene k uses seed + k)")
    options.add_out(parser)
    options.add_scenario(parser)
    options.add_parallel(parser)
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from executor.commands.usage import EXIT_OK, EXIT_PARTIAL, UserError, scenario_errors
    from executor.commands.execute import execution_params, load_goal
    from executor.experiments.evaluation import evaluate_task
    from executor.motion.goal_reach import UnreachableGoalError
    from executor.progress import progress_bar
    from executor.commands.run_folder import claim_out
    from executor.world.scenario import load_scenario
    from perception.files import write_json_atomic

    if args.scenes < 1:
        raise UserError(f"--scenes {args.scenes} must be at least 1")
    if args.workers < 1:
        raise UserError(f"--workers {args.workers} must be at least 1")
    scenario = load_scenario(args.scenario)
    goal, source = load_goal(args, scenario)
    claim_out(args)

    def progress(k: int, report) -> None:  # noqa: ANN001 (an ExecutionReport)
        f = report.figures
        print(f"scene {k + 1}/{args.scenes} (seed {report.seed}): {f['completed_true']}/{f['true_work']} of the task "
              f"done, {f['missed']} missed, {f['wrong_moves']} wrong moves, {len(report.disturbed)} disturbed, "
              f"{report.timing.wall_s:.0f} s", flush=True)

    spread = args.workers > 1 or args.ray is not None
    where = f"on Ray ({args.ray})" if args.ray is not None else f"over {args.workers} processes"
    try:
        # A layout the scenario cannot draw is a LayoutError, a RuntimeError: named first.
        with scenario_errors(scenario), progress_bar(f"{args.scenes} scenes {where}", total=args.scenes,
                                                     enabled=spread) as update:
            evaluation = evaluate_task(
                scenario, goal, args.task, scenes=args.scenes, seed=args.seed, time_step=args.time_step,
                progress=progress, workers=args.workers, ray_address=args.ray,
                finished=lambda done, total: update(done, total, "scenes"), scenes_with_room=args.scenes_with_room,
                params=execution_params(args),
            )
    except RuntimeError as err:
        if "--ray needs Ray" in str(err):
            raise UserError(str(err)) from None
        raise
    except UnreachableGoalError as err:
        raise UserError(f"{args.goal or 'the taught goal'}: {err}") from None
    document = evaluation.to_json()
    document = {**{k: v for k, v in document.items() if k != "reports"}, "source": source,
                "scenario": scenario.source_path or scenario.name, "reports": document["reports"]}
    path = write_json_atomic(Path(args.out) / "evaluation.json", document)
    for run in document["runs_failed"]:
        print(f"scene of seed {run['seed']} could not start: {run['failure']}")
    for key in ("true_work", "completion_true", "missed", "wrong_moves", "wrong_move_rate", "success_rate_selected",
                "disturbed_rate", "false_clearly", "planning_s_median", "realtime_factor_median"):
        print(f"{key:24s} {document[key]}")
    if document["true_work"] == 0:
        print(f"{'':24s} the task wanted nothing moved in any of these scenes: nothing was measured, "
              "and that is not a success")
    for why, count in document["missed_by"].items():
        print(f"{'missed by':24s} {count} x {why}")
    print(f"{'verdicts (true)':24s} {document['verdict_counts']['true']}")
    print(f"{'verdicts (learned)':24s} {document['verdict_counts']['learned']}")
    print(f"{'stages':24s} {document['stage_counts']}")
    room = document["room"]
    print(f"{'room (in thought)':24s} {room['learned_region']} of {room['objects']} selected fit the learned region, "
          f"{room['true_region']} the true one")
    if document["moved_aside"]:
        print(f"{'moved aside':24s} {document['moved_aside']} objects the goal does not select, out of the way of "
              "ones it does")
    if document["redrawn"]:
        print(f"{'layouts set aside':24s} {document['redrawn']}, their target too full for their work "
              "(--scenes-with-room)")
    print(path)
    return EXIT_OK if evaluation.succeeded else EXIT_PARTIAL
