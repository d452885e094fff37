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
            "  grounded teach --task tidy --dataset my_robot.json --library lib.json --out runs/mine\n"
            "  grounded teach --task T5 --teachers 1 --demos 2 --library runs/lib.json --ask 3 --answer terminal "
            "--out runs/t5q\n"
            "with --ask N it asks up to N questions after learning, each in a fresh scene of the task, and also "
            "writes DIR/answers_T.json (replay it with --answers-file) and, with --answer terminal, "
            "DIR/question_K.png"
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
    parser.add_argument(
        "--ask", type=int, default=0, metavar="N",
        help="after learning from the demonstrations, ask up to N questions (should this object be moved too? "
        "would it be done here? does the colour matter?), each in a fresh scene of the task, and learn from "
        "the answers (needs --library with concepts)",
    )
    parser.add_argument(
        "--answer", choices=("teacher", "terminal", "replay"), default=None,
        help="who answers the questions: the simulated teacher, from the task's true predicate (default); a "
        "person at the terminal (y / n / skip, or done when the object asked about is one of them and "
        "already in place; the scene's image with the object marked written to DIR); or "
        "the answers of --answers-file, replayed",
    )
    parser.add_argument(
        "--answers-file", default=None, metavar="FILE",
        help="answers to replay (an answers_T.json or goal file an earlier --ask run wrote); implies --answer "
        "replay",
    )
    parser.add_argument(
        "--wrong-answers", type=float, default=0.0, metavar="P",
        help="the simulated teacher answers wrongly with probability P, drawn from --seed (default 0)",
    )
    parser.set_defaults(run=run)


def _answerer(args: argparse.Namespace, scenario, out):
    """Who answers --ask's questions, from --answer, --answers-file and --wrong-answers."""
    from executor.teaching.asking import ReplayAnswerer, SimulatedTeacher, TerminalAnswerer

    kind = args.answer or ("replay" if args.answers_file else "teacher")
    if kind == "replay":
        return ReplayAnswerer(args.answers_file)
    if kind == "terminal":
        return TerminalAnswerer(scenario, out)
    return SimulatedTeacher(scenario, args.task, args.wrong_answers, seed=args.seed)


def _check_asking(args: argparse.Namespace, scenario) -> None:
    from executor.commands.usage import UserError

    asking = ("--answer", args.answer), ("--answers-file", args.answers_file), ("--wrong-answers", args.wrong_answers)
    if args.ask < 0:
        raise UserError(f"--ask {args.ask} must be at least 0")
    if not args.ask:
        given = [name for name, value in asking if value]
        if given:
            raise UserError(f"{', '.join(given)} only apply with --ask N: give the number of questions to ask")
        return
    if args.library is None or args.no_transfer:
        fix = "drop --no-transfer"
        if args.library is None:
            task = scenario.tasks.get(args.task)
            sources = task.transfer_from if task is not None and task.transfer_from else ("SOURCE",)
            fix = "teach its source tasks into a library first ({}), then add --library lib.json".format(
                "; ".join(f"grounded teach --task {t} --library lib.json --out runs/{t.lower()} --no-transfer"
                          for t in sources))
        raise UserError("--ask needs --library FILE with concepts and no --no-transfer: the questions are about "
                        f"which of its concepts the task uses; {fix}")
    if args.task not in scenario.tasks:
        raise UserError(f"--ask draws its scenes from the scenario, which has no task {args.task!r}; add the task "
                        f"to a scenario (--scenario) to ask about it")
    if args.answer == "replay" and not args.answers_file:
        raise UserError("--answer replay needs --answers-file FILE")
    if args.answers_file and args.answer not in (None, "replay"):
        raise UserError(f"--answers-file replays answers; it does not go with --answer {args.answer}")
    if not 0.0 <= args.wrong_answers < 0.5:
        raise UserError(f"--wrong-answers {args.wrong_answers} must be in [0, 0.5)")
    if args.wrong_answers and (args.answer or ("replay" if args.answers_file else "teacher")) != "teacher":
        raise UserError("--wrong-answers is the simulated teacher's; it does not go with --answer "
                        f"{args.answer or 'replay'}")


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
    _check_asking(args, scenario)
    percepts = dataset.percepts if dataset is not None else BASE_PERCEPTS
    # Learned with the library as it is now; other commands may add to the file meanwhile,
    # and this task's concepts are merged into the file as it is then.
    library = ConceptLibrary.load_or_new(args.library, percepts=percepts) if args.library else None
    out = claim_out(args)
    asked = None
    try:
        with progress_bar(f"teaching {args.task}", enabled=dataset is None) as update:
            if args.ask:
                from executor.teaching.asking import AskingError, teach_asking

                answerer = _answerer(args, scenario, out)
                try:
                    result, asked = teach_asking(
                        args.task, scenario=scenario, library=library, answerer=answerer, count=args.ask,
                        seed=args.seed, dataset=dataset, teachers=teachers, teacher_names=names,
                        per_teacher=args.demos, keep_images=args.answer == "terminal", progress=update,
                    )
                except AskingError as err:
                    raise UserError(str(err)) from None
            else:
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
    if asked is not None:
        from executor.teaching.asking import write_questions

        paths.update(write_questions(result, asked, out))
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
