"""`grounded teach`: demonstrations in, a learned goal and new concepts out."""

import argparse


def register(subparsers: argparse._SubParsersAction) -> None:
    from executor.commands import options

    parser = subparsers.add_parser(
        "teach",
        help="learn a task's goal from demonstrations and ground new concepts into a library",
        description=(
            "Record demonstrations of a task by the simulated teachers (observed through the overhead "
            "camera and perception), or load them from a dataset file, learn the goal (criteria hC and "
            "expectations hE) with the concepts of the library, ground the models that fell back to "
            "continuous ones as new concepts, and write the goal and a summary."
        ),
        epilog=(
            "writes DIR/goal_T.json, DIR/summary_T.txt, DIR/dataset_T.json and adds the new concepts to the "
            "library (several teach commands may update one library at once)\n"
            "examples:\n"
            "  grounded teach --task T1 --library runs/lib.json --out runs/t1 --no-transfer\n"
            "  grounded teach --task T5 --teachers 1 --demos 2 --library runs/lib.json --out runs/t5\n"
            "  grounded teach --task tidy --dataset my_robot.json --library lib.json --out runs/mine"
        ),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    options.add_task(parser)
    options.add_teachers(parser)
    options.add_library(parser)
    options.add_out(parser)
    options.add_scenario(parser)
    options.add_seed(parser, "the demonstrations")
    parser.add_argument(
        "--dataset", default=None, metavar="FILE", help="learn from this dataset JSON instead of recording"
    )
    parser.add_argument(
        "--no-transfer",
        action="store_true",
        help="learn with continuous models only, then ground them (as the paper did for T1 and T2)",
    )
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from executor.commands.usage import UserError
    from executor.progress import progress_bar
    from executor.commands.execute import require_task
    from executor.commands.run_folder import claim_out
    from executor.world.scenario import load_scenario
    from executor.teaching.teachers import load_teachers
    from executor.teaching.teaching import teach_task, with_merged_ids, write_teaching
    from learning.concepts import ConceptLibrary
    from learning.learner import NoUsableDemonstrationsError
    from perception.percepts import BASE_PERCEPTS
    from perception.files import DataFormatError
    from perception.state import Dataset

    scenario = load_scenario(args.scenario)
    dataset = Dataset.load(args.dataset) if args.dataset else None
    if dataset is None and args.task not in scenario.tasks:
        raise UserError(
            f"unknown task {args.task!r}; the scenario's tasks are {', '.join(sorted(scenario.tasks))} "
            "(or pass --dataset FILE with demonstrations of your own task)"
        )
    if dataset is None:
        require_task(scenario, args.task)
    teachers = load_teachers(args.teachers_file)
    names = None
    if args.teachers is not None:
        if not 1 <= args.teachers <= len(teachers.teachers):
            raise UserError(f"--teachers {args.teachers} must be between 1 and {len(teachers.teachers)}")
        names = [t.name for t in teachers.teachers[: args.teachers]]
    if args.demos is not None and args.demos < 1:
        raise UserError(f"--demos {args.demos} must be at least 1")
    percepts = dataset.percepts if dataset is not None else BASE_PERCEPTS
    # Learned with the library as it is now; other commands may add to the file meanwhile,
    # and this task's concepts are merged into the file as it is then.
    library = ConceptLibrary.load_or_new(args.library, percepts=percepts) if args.library else None
    out = claim_out(args)
    try:
        with progress_bar(f"teaching {args.task}", enabled=dataset is None) as update:
            result = teach_task(
                args.task,
                scenario=scenario,
                seed=args.seed,
                library=library,
                transfer=not args.no_transfer,
                dataset=dataset,
                teachers=teachers,
                teacher_names=names,
                per_teacher=args.demos,
                progress=update,
            )
    except NoUsableDemonstrationsError as err:
        raise UserError(str(err)) from None
    except DataFormatError as err:
        raise (err.with_path(args.dataset) if args.dataset and err.path is None else err) from None
    notes = []
    if library is not None:
        # Merged first: the goal written below names the ids its concepts got in the file.
        merged = library.save_merged(args.library)
        result = with_merged_ids(result, merged, library)
        if merged.renamed:
            notes.append(f"{args.library} was changed by another command while {args.task} was taught: its "
                         f"{len(merged.added)} new concepts were added to what is there now, as "
                         f"{', '.join(merged.added)}")
        used = {t.concept_id for t in (*result.goal.criteria, *result.goal.expectations)}
        gone = [cid for cid in merged.lost if cid in used]
        if gone:
            notes.append(f"the goal uses {', '.join(gone)}, which another command removed from {args.library} "
                         "meanwhile; the goal keeps their models")
    paths = write_teaching(result, out)
    paths["dataset"] = result.dataset.save(out / f"dataset_{args.task}.json")
    if library is not None:
        paths["library"] = merged.path
    print(Path(paths["summary"]).read_text(), end="")
    print()
    for note in notes:
        print(f"note: {note}")
    for name, path in paths.items():
        print(f"{name:8s} {path}")
    return 0
