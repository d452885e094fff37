"""`grounded experiment`: the paper's experiment, re-run in simulation."""

import argparse

PROTOCOLS = {
    "paper": "five teachers x eight demonstrations of T1-T5, 20 orderings, 25 held-out scenes per task",
    "small": "two teachers x four demonstrations, 5 orderings, 2 held-out scenes per task (a quick check)",
}


def register(subparsers: argparse._SubParsersAction) -> None:
    from executor.commands import options

    parser = subparsers.add_parser(
        "experiment",
        help="re-run the paper's experiment (Table I, the curves, the concepts), or the teach-then-execute curve",
        description=(
            "The experiments: the paper's (five simulated teachers demonstrate T1-T5; T1 and T2 ground a concept "
            "library; T3-T5 are learned with and without it), in its full or a small protocol; and the "
            "teach-then-execute curve (goals learned from n demonstrations, with the concepts and without, "
            "executed by the humanoid in new scenes and measured over the whole task)."
        ),
        epilog="example: grounded experiment paper --out runs/paper\n"
               "         grounded experiment teach-execute --out runs/teach_execute --workers 2",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    which = parser.add_subparsers(dest="experiment", metavar="EXPERIMENT", required=True)
    for protocol, text in PROTOCOLS.items():
        paper = which.add_parser(
            protocol,
            help=f"the paper's experiment: {text}",
            description=(
                "Five simulated teachers demonstrate T1-T5; T1 and T2 ground a concept library; T3-T5 are "
                f"learned with and without it ({text}). Writes results.json (table1, learning_curve, concepts, "
                "heldout), table1.md (the paper's Table I beside ours), fig5_learning_curve.png, "
                "fig4_concepts.png and concepts.json. Demonstrations are cached (.cache/), so a second "
                "run does not re-render."
            ),
            epilog=f"example: grounded experiment {protocol} --out runs/{protocol}",
            formatter_class=argparse.RawDescriptionHelpFormatter,
        )
        options.add_out(paper)
        options.add_scenario(paper)
        options.add_seed(paper, "demonstrations, orderings and held-out scenes")
        options.add_teachers(paper)
        paper.add_argument("--orderings", type=int, default=None, help="random orderings per learning curve")
        paper.add_argument("--heldout-scenes", type=int, default=None,
                           help="fresh scenes per task for held-out accuracy")
        paper.add_argument("--no-cache", action="store_true", help="record every demonstration again")
        options.add_parallel(paper)
        paper.set_defaults(run=run, protocol=protocol)
    _register_teach_execute(which)
    _register_generalisation(which)
    _register_ideal(which)
    _register_questions(which)


# The teach-execute protocol's defaults, as its help states them (executor.experiments.teach_execute
# holds them; that module imports Drake, which building the parser must not, and
# tests/executor/test_teach_execute.py checks that the two agree).
TEACH_EXECUTE_DEFAULTS = {"tasks": "T3,T4,T5", "demos": "1,2,3,5,all", "orderings": 2, "scenes": 2}


def _register_teach_execute(which: argparse._SubParsersAction) -> None:
    from executor.commands import options

    defaults = TEACH_EXECUTE_DEFAULTS
    parser = which.add_parser(
        "teach-execute",
        help="how many demonstrations until the robot does a task in new scenes, with concepts and without",
        description=(
            "For each task and n, goals learned from the first n demonstrations of K random orderings, with "
            "the concepts of the task's transfer_from tasks (grounded) and with continuous models only; each "
            "executed by the humanoid in the same S new scenes (the first layout of each scene seed, as the "
            "scenario draws it) and measured over the whole task: completion_true (the share of the objects "
            "the task wants moved that end in its target), wrong_move_rate and the share missed, with their "
            "spread over the orderings. A goal learned from several orderings is executed once per scene."
        ),
        epilog=(
            "writes DIR/teach_execute.json and DIR/fig_teach_execute.png\n"
            "example: grounded experiment teach-execute --out runs/teach_execute --workers 2\n"
            "         grounded experiment teach-execute --tasks T5 --demos 1,3,all --orderings 2 --scenes 4 --out runs/te"
        ),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    options.add_out(parser)
    options.add_scenario(parser)
    options.add_seed(parser, "demonstrations, orderings and scenes")
    parser.add_argument("--tasks", default=defaults["tasks"], metavar="T,T,...",
                        help=f"the tasks (default {defaults['tasks']}; each needs transfer_from)")
    parser.add_argument("--demos", default=defaults["demos"], metavar="N,N,...",
                        help=f"numbers of demonstrations learned from, 'all' for all (default {defaults['demos']})")
    parser.add_argument("--teachers", type=int, default=None, metavar="K",
                        help="how many of the simulated teachers demonstrate (default: all)")
    parser.add_argument("--per-teacher", type=int, default=None, metavar="N",
                        help="demonstrations per teacher and task (default: the teachers file's, 8)")
    parser.add_argument("--teachers-file", default=None, metavar="FILE",
                        help="teacher profiles YAML (default: scenarios/teachers.yaml)")
    parser.add_argument("--orderings", type=int, default=defaults["orderings"], metavar="K",
                        help=f"random orderings of each task's demonstrations (default {defaults['orderings']})")
    parser.add_argument("--scenes", type=int, default=defaults["scenes"], metavar="S",
                        help=f"new scenes every goal is executed in (default {defaults['scenes']})")
    parser.add_argument("--leave-others", action="store_true",
                        help="move only the objects the goals select (default: others may be moved out of the way)")
    options.add_parallel(parser)
    parser.set_defaults(run=run_teach_execute_command)


def _register_generalisation(which: argparse._SubParsersAction) -> None:
    from executor.commands import options

    parser = which.add_parser(
        "generalisation",
        help="the learner on tasks it was not tuned on: held-out scores against n, grounded and continuous",
        description=(
            "Every task of the scenario that names transfer_from tasks (default scenario: "
            "scenarios/generalisation.scenario.yaml, T3-T11) is learned from the first n demonstrations of "
            "--orderings random orderings, with the library its transfer_from tasks ground (taught by the "
            "default teachers) and without, for the default teachers and for --teachers-file's (default: "
            "scenarios/unusual_teachers.yaml); every goal is scored on fresh scenes (the mean of criteria "
            "precision and recall and goal precision and recall against the true predicate). Writes "
            "generalisation.json and generalisation.png. Demonstrations are cached (.cache/)."
        ),
        epilog="examples:\n  grounded experiment generalisation --out runs/gen --workers 2"
               "\n  grounded experiment generalisation --out runs/gen --tasks T6,T7 --orderings 3",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    _add_suite_options(parser)
    options.add_choice_sets(parser)
    options.add_parallel(parser)
    parser.set_defaults(run=run_generalisation_command)


def _add_suite_options(parser: argparse.ArgumentParser) -> None:
    from executor.commands import options

    options.add_out(parser)
    options.add_scenario(parser, "scenarios/generalisation.scenario.yaml")
    options.add_seed(parser, "demonstrations, orderings and held-out scenes")
    parser.add_argument("--tasks", default=None, metavar="T6,T7,...",
                        help="the tasks to measure (default: every task with transfer_from)")
    parser.add_argument("--teachers-file", default=None, metavar="FILE",
                        help="the second teacher set (default: scenarios/unusual_teachers.yaml)")
    parser.add_argument("--demos", type=int, default=None, metavar="N",
                        help="demonstrations per teacher (default: each teachers file's)")
    parser.add_argument("--orderings", type=int, default=None, help="random orderings per curve (default 20)")
    parser.add_argument("--heldout-scenes", type=int, default=None, help="fresh scenes per task for the score")
    parser.add_argument("--no-cache", action="store_true", help="record every demonstration again")


def _register_ideal(which: argparse._SubParsersAction) -> None:
    from executor.commands import options

    parser = which.add_parser(
        "ideal",
        help="what n demonstrations tell at all: an ideal observer, told kinds, colours and hE, on the suite",
        description=(
            "The generalisation experiment's demonstrations, orderings and held-out scenes, learned by an "
            "ideal observer instead of the robot: it is told each object's kind and colour and where the task "
            "puts objects, and takes the most probable of the conjunctions kind (one or any) x colour (one or "
            "any) x source place, under the size principle and under the teacher's choice among the scene's "
            "objects, with a prior of --any-bonus nats for each of kind and colour that is 'any' "
            "(docs/learner.md). Its held-out score bounds what a learner of that family can reach from n "
            "demonstrations with that prior. Writes ideal.json and prints the scores at n = 2 and 3."
        ),
        epilog="examples:\n  grounded experiment ideal --out runs/ideal"
               "\n  grounded experiment ideal --out runs/ideal --tasks T5,T8,T10 --any-bonus 0,2",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    _add_suite_options(parser)
    parser.add_argument("--any-bonus", default="-1,0,1,2,3", metavar="B,...",
                        help="the priors: nats for each of kind and colour that is 'any' (default -1,0,1,2,3)")
    options.add_parallel(parser)
    parser.set_defaults(run=run_ideal_command)


# The questions experiment's defaults, as its help states them (executor.questions_experiment
# holds them and imports Drake; tests/executor/test_asking.py checks that the two agree).
QUESTIONS_DEFAULTS = {"orderings": 20, "q": "0,1,2,3,5", "demonstrations": 2, "heldout_scenes": 25,
                      "execute_orderings": 2, "execute_scenes": 1}


def _register_questions(which: argparse._SubParsersAction) -> None:
    from executor.commands import options

    defaults = QUESTIONS_DEFAULTS
    parser = which.add_parser(
        "questions",
        help="n demonstrations + q questions the robot asks, against n + q demonstrations and q random questions",
        description=(
            "For every task with transfer_from (default scenario: scenarios/generalisation.scenario.yaml, T3-T11), "
            "the grounded learner learns from the first n demonstrations of --orderings random orderings, then "
            "asks q questions, each in a fresh scene of the task, answered by the simulated teacher from the "
            "task's true predicate: the questions of the largest information gain per cost (chosen), or drawn "
            "at random from the same pool (random); beside them, the first n + q demonstrations alone (passive). "
            "Every goal gets the held-out score of the generalisation experiment on fresh scenes never asked "
            "in; for T3-T5 the goals of the first --execute-orderings orderings are executed too "
            "(completion_true). Writes questions.json and questions.png."
        ),
        epilog="examples:\n  grounded experiment questions --out runs/questions"
               "\n  grounded experiment questions --out runs/q5 --scenario scenarios/default.scenario.yaml "
               "--tasks T5 --orderings 20 --execute-orderings 0",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    options.add_out(parser)
    options.add_scenario(parser, "scenarios/generalisation.scenario.yaml")
    options.add_seed(parser, "demonstrations, orderings, question scenes, held-out scenes and random questions")
    parser.add_argument("--tasks", default=None, metavar="T3,T5,...",
                        help="the tasks (default: every task with transfer_from)")
    parser.add_argument("--orderings", type=int, default=defaults["orderings"], metavar="K",
                        help=f"random orderings of each task's demonstrations (default {defaults['orderings']})")
    parser.add_argument("--q", default=defaults["q"], metavar="Q,Q,...",
                        help=f"numbers of questions measured at (default {defaults['q']})")
    parser.add_argument("--demonstrations", type=int, default=defaults["demonstrations"], metavar="N",
                        help=f"demonstrations learned from before asking (default {defaults['demonstrations']})")
    parser.add_argument("--heldout-scenes", type=int, default=defaults["heldout_scenes"], metavar="S",
                        help=f"fresh scenes per task for the score (default {defaults['heldout_scenes']})")
    parser.add_argument("--wrong-answers", type=float, default=0.0, metavar="P",
                        help="the simulated teacher answers wrongly with probability P (default 0)")
    parser.add_argument("--execute-orderings", type=int, default=defaults["execute_orderings"], metavar="K",
                        help="for T3-T5, execute the goals of the first K orderings (0: none; default "
                        f"{defaults['execute_orderings']})")
    parser.add_argument("--execute-scenes", type=int, default=defaults["execute_scenes"], metavar="S",
                        help=f"scenes each executed goal runs in (default {defaults['execute_scenes']})")
    parser.add_argument("--teachers", type=int, default=None, metavar="K",
                        help="how many of the simulated teachers demonstrate (default: all)")
    parser.add_argument("--per-teacher", type=int, default=None, metavar="N",
                        help="demonstrations per teacher and task (default: the teachers file's, 8)")
    parser.add_argument("--teachers-file", default=None, metavar="FILE",
                        help="teacher profiles YAML (default: scenarios/teachers.yaml)")
    parser.add_argument("--no-cache", action="store_true", help="record every demonstration again")
    options.add_choice_sets(parser)
    options.add_parallel(parser)
    parser.set_defaults(run=run_questions_command)


def run_questions_command(args: argparse.Namespace) -> int:
    """`grounded experiment questions`: questions.json, questions.png and a table."""
    import time

    from executor.commands import options
    from executor.commands.usage import UserError, scenario_errors
    from executor.experiments.questions_experiment import QuestionsConfig, run_questions
    from executor.teaching.recording import DEFAULT_CACHE
    from executor.commands.run_folder import claim_out
    from executor.world.scenario import SCENARIOS_DIR, load_scenario
    from executor.teaching.teachers import load_teachers

    scenario = load_scenario(args.scenario or SCENARIOS_DIR / "generalisation.scenario.yaml")
    teachers = load_teachers(args.teachers_file)
    tasks = None
    if args.tasks is not None:
        tasks = [t.strip() for t in args.tasks.split(",") if t.strip()]
        unknown = [t for t in tasks if t not in scenario.tasks]
        if unknown or not tasks:
            raise UserError(f"--tasks {args.tasks}: unknown tasks {unknown}; the scenario's tasks are "
                            f"{', '.join(scenario.tasks)}")
    parts = [p.strip() for p in args.q.split(",") if p.strip()]
    if not parts or not all(p.isdigit() for p in parts):
        raise UserError(f"--q {args.q}: expected numbers of questions >= 0, such as 0,1,2,3,5")
    if args.workers < 1:
        raise UserError(f"--workers {args.workers} must be at least 1")
    names = None
    if args.teachers is not None:
        if not 1 <= args.teachers <= len(teachers.teachers):
            raise UserError(f"--teachers {args.teachers} must be between 1 and {len(teachers.teachers)}")
        names = tuple(t.name for t in teachers.teachers[: args.teachers])
    if args.per_teacher is not None and args.per_teacher < 1:
        raise UserError(f"--per-teacher {args.per_teacher} must be at least 1")
    try:
        config = QuestionsConfig(seed=args.seed, orderings=args.orderings, demonstrations=args.demonstrations,
                                 q_values=tuple(int(p) for p in parts), heldout_scenes=args.heldout_scenes,
                                 wrong_answer_rate=args.wrong_answers, execute_orderings=args.execute_orderings,
                                 execute_scenes=args.execute_scenes, teacher_names=names,
                                 per_teacher=args.per_teacher)
    except ValueError as err:
        raise UserError(str(err)) from None
    claim_out(args)
    start = time.perf_counter()
    try:
        with scenario_errors(scenario):
            document = run_questions(scenario, args.out, tasks=tasks, config=config, teachers=teachers,
                                     learner=options.learner_of(args),
                                     cache_dir=None if args.no_cache else DEFAULT_CACHE, workers=args.workers,
                                     ray_address=args.ray, progress=print)
    except ValueError as err:
        raise UserError(str(err)) from None
    print()
    print(questions_table(document))
    print(f"\nwrote {args.out}/questions.json and questions.png in {time.perf_counter() - start:.0f} s")
    return 0


def questions_table(document: dict) -> str:
    """The held-out scores as a markdown table: a row per task and arm, a column per q."""
    first = next(iter(document["tasks"].values()))
    n = first["demonstrations"]
    lines = [f"| task | {n} demonstrations + | " + " | ".join(f"q = {q}" for q in first["q"]) + " | all (n) |",
             "|---|---|" + "---|" * len(first["q"]) + "---|"]
    for task, row in document["tasks"].items():
        for arm, name in (("chosen", "chosen questions"), ("random", "random questions"),
                          ("passive", "q more demonstrations")):
            cells = " | ".join(f"{v:.3f}" for v in row[arm])
            lines.append(f"| {task} | {name} | {cells} | {row['all_demonstrations']:.3f} ({row['total_demonstrations']}) |")
        if "completion_true" in row:
            for arm in ("chosen", "passive", "random"):
                cells = " | ".join("-" if v is None else f"{v:.2f}" for v in row["completion_true"][arm])
                lines.append(f"| {task} | completion_true, {arm} | {cells} | |")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    import dataclasses
    import time
    from pathlib import Path

    from executor.commands.usage import UserError, scenario_errors
    from executor.experiments.experiment import ExperimentConfig, run_experiment
    from executor.teaching.recording import DEFAULT_CACHE
    from executor.commands.run_folder import claim_out
    from executor.world.scenario import load_scenario
    from executor.teaching.teachers import load_teachers

    scenario = load_scenario(args.scenario)
    teachers = load_teachers(args.teachers_file)
    config = ExperimentConfig(seed=args.seed)
    if args.protocol == "small":
        names = tuple(t.name for t in teachers.teachers[:2])
        config = dataclasses.replace(config, orderings=5, heldout_scenes=2, teacher_names=names, per_teacher=4,
                                     curve_teachers=2)
    if args.teachers is not None:
        if not 1 <= args.teachers <= len(teachers.teachers):
            raise UserError(f"--teachers {args.teachers} must be between 1 and {len(teachers.teachers)}")
        config = dataclasses.replace(config, teacher_names=tuple(t.name for t in teachers.teachers[: args.teachers]),
                                     curve_teachers=min(config.curve_teachers, args.teachers))
    for name, value in (("demos", args.demos), ("orderings", args.orderings), ("heldout_scenes", args.heldout_scenes)):
        if value is not None:
            if value < 1:
                raise UserError(f"--{name.replace('_', '-')} {value} must be at least 1")
            config = dataclasses.replace(config, **{"per_teacher" if name == "demos" else name: value})
    if args.workers < 1:
        raise UserError(f"--workers {args.workers} must be at least 1")
    claim_out(args)
    start = time.perf_counter()
    try:
        with scenario_errors(scenario):
            results = run_experiment(scenario, args.out, config=config, teachers=teachers,
                                     cache_dir=None if args.no_cache else DEFAULT_CACHE,
                                     workers=args.workers, ray_address=args.ray)
    except RuntimeError as err:
        if "--ray needs Ray" in str(err):
            raise UserError(str(err)) from None
        raise
    out = Path(args.out)
    print((out / "table1.md").read_text())
    curve = results["learning_curve"]
    print(f"Learning curve of {curve['task']} (coverage, first 10 n):")
    print("  n           " + " ".join(f"{n:5d}" for n in curve["n"][:10]))
    print("  continuous  " + " ".join(f"{v:5.2f}" for v in curve["continuous"][:10]))
    print("  grounded    " + " ".join(f"{v:5.2f}" for v in curve["grounded"][:10]))
    print("\nConcepts:")
    for c in results["concepts"]:
        info = c["informativeness"]
        print(f"  {c['id']:4s} {c['base_percept']:15s} {c['task']} {c['role']:11s} {c['label']!r:28s} "
              f"informativeness {'-' if info is None else f'{info:.2f}'}")
    print("\nHeld-out accuracy (criteria P/R, goal P/R):")
    for task, h in results["heldout"].items():
        fmt = lambda v: " -  " if v is None else f"{v:.2f}"  # noqa: E731
        print(f"  {task} ({h['goal_used']:10s}, {h['objects']} objects): {fmt(h['criteria_precision'])} "
              f"{fmt(h['criteria_recall'])}  {fmt(h['goal_precision'])} {fmt(h['goal_recall'])}")
    print(f"\nwrote {out}/results.json, table1.md, fig5_learning_curve.png, fig4_concepts.png, concepts.json "
          f"in {time.perf_counter() - start:.0f} s")
    return 0


def run_teach_execute_command(args: argparse.Namespace) -> int:
    import time
    from pathlib import Path

    from executor.commands.usage import UserError
    from executor.execution.params import ExecutionParams
    from executor.world.scenario import load_scenario
    from executor.experiments.teach_execute import TeachExecuteConfig, parse_demos, run_teach_execute
    from executor.teaching.teachers import load_teachers

    scenario = load_scenario(args.scenario)
    teachers = load_teachers(args.teachers_file)
    tasks = tuple(t.strip() for t in args.tasks.split(",") if t.strip())
    unknown = [t for t in tasks if t not in scenario.tasks]
    if unknown:
        raise UserError(f"--tasks: unknown {', '.join(unknown)}; the scenario's tasks are "
                        f"{', '.join(sorted(scenario.tasks))}")
    names = None
    if args.teachers is not None:
        if not 1 <= args.teachers <= len(teachers.teachers):
            raise UserError(f"--teachers {args.teachers} must be between 1 and {len(teachers.teachers)}")
        names = tuple(t.name for t in teachers.teachers[: args.teachers])
    if args.workers < 1:
        raise UserError(f"--workers {args.workers} must be at least 1")
    if args.per_teacher is not None and args.per_teacher < 1:
        raise UserError(f"--per-teacher {args.per_teacher} must be at least 1")
    try:
        config = TeachExecuteConfig(tasks=tasks, demos=parse_demos(args.demos), orderings=args.orderings,
                                    scenes=args.scenes, seed=args.seed, teacher_names=names,
                                    per_teacher=args.per_teacher)
    except ValueError as err:
        raise UserError(str(err)) from None
    params = ExecutionParams(make_room=0) if args.leave_others else ExecutionParams()
    from executor.progress import progress_bar
    from executor.commands.run_folder import claim_out

    claim_out(args)
    start = time.perf_counter()

    try:
        with progress_bar("teach-execute", enabled=True) as update:
            document = run_teach_execute(scenario, args.out, config=config, teachers=teachers, params=params,
                                         workers=args.workers, ray_address=args.ray, progress=update)
    except ValueError as err:
        raise UserError(str(err)) from None
    for task, row in document["tasks"].items():
        print(f"{task} ({row['demonstrations']} demonstrations): completion_true (mean over orderings)")
        print("  n           " + " ".join(f"{n:5d}" for n in row["n"]))
        for mode in ("grounded", "continuous"):
            means = row[mode]["completion_true"]["mean"]
            print(f"  {mode:11s} " + " ".join("   - " if v is None else f"{v:5.2f}" for v in means))
    out = Path(args.out)
    print(f"\nwrote {out / 'teach_execute.json'} and {out / 'fig_teach_execute.png'} ({document['executions']} "
          f"executions of {document['goals']} goals) in {time.perf_counter() - start:.0f} s")
    return 0


def _suite_args(args: argparse.Namespace):
    """The scenario, teacher sets, protocol and tasks that the generalisation experiment's
    options name (the ideal observer's too)."""
    import dataclasses
    from pathlib import Path

    from executor.commands.usage import UserError
    from executor.experiments.generalisation import GeneralisationConfig
    from executor.teaching.teachers import load_teachers
    from executor.world.scenario import SCENARIOS_DIR, load_scenario

    scenario = load_scenario(args.scenario or SCENARIOS_DIR / "generalisation.scenario.yaml")
    extra = Path(args.teachers_file) if args.teachers_file else SCENARIOS_DIR / "unusual_teachers.yaml"
    sets = {"default": load_teachers(None), extra.name.split(".")[0]: load_teachers(extra)}
    if len(sets) < 2:
        raise UserError(f"--teachers-file {extra}: its name is the default set's; rename the file")
    config = GeneralisationConfig(seed=args.seed)
    for name, value in (("orderings", args.orderings), ("heldout_scenes", args.heldout_scenes), ("per_teacher", args.demos)):
        if value is not None:
            if value < 1:
                raise UserError(f"--{'demos' if name == 'per_teacher' else name.replace('_', '-')} {value} must be at least 1")
            config = dataclasses.replace(config, **{name: value})
    if args.workers < 1:
        raise UserError(f"--workers {args.workers} must be at least 1")
    tasks = None
    if args.tasks is not None:
        tasks = [t.strip() for t in args.tasks.split(",") if t.strip()]
        unknown = [t for t in tasks if t not in scenario.tasks]
        if unknown or not tasks:
            raise UserError(f"--tasks {args.tasks}: unknown tasks {unknown}; the scenario's tasks are "
                            f"{', '.join(scenario.tasks)}")
    return scenario, sets, config, tasks


def run_generalisation_command(args: argparse.Namespace) -> int:
    """`grounded experiment generalisation`: the suite's table, figure and JSON."""
    import time

    from executor.commands import options
    from executor.commands.run_folder import claim_out
    from executor.commands.usage import scenario_errors
    from executor.experiments.generalisation import run_generalisation
    from executor.teaching.recording import DEFAULT_CACHE

    scenario, sets, config, tasks = _suite_args(args)
    claim_out(args)
    start = time.perf_counter()
    # A source task its teachers could not demonstrate grounds no library: the scenario's to fix.
    with scenario_errors(scenario):
        document = run_generalisation(scenario, args.out, teacher_sets=sets, tasks=tasks, config=config,
                                      learner=options.learner_of(args),
                                      cache_dir=None if args.no_cache else DEFAULT_CACHE, workers=args.workers,
                                      ray_address=args.ray, progress=print)
    print()
    print(generalisation_table(document))
    print(f"\nwrote {args.out}/generalisation.json and generalisation.png in {time.perf_counter() - start:.0f} s")
    return 0


def run_ideal_command(args: argparse.Namespace) -> int:
    """`grounded experiment ideal`: the ideal observer's held-out scores, tables at n = 2 and 3."""
    import time

    from executor.commands.run_folder import claim_out
    from executor.commands.usage import UserError, scenario_errors
    from executor.experiments.ideal import ideal_table, run_ideal
    from executor.teaching.recording import DEFAULT_CACHE

    scenario, sets, config, tasks = _suite_args(args)
    try:
        bonuses = [float(b) for b in args.any_bonus.split(",") if b.strip()]
    except ValueError:
        raise UserError(f"--any-bonus {args.any_bonus}: expected numbers of nats separated by commas, e.g. 0,1,2")
    if not bonuses:
        raise UserError(f"--any-bonus {args.any_bonus!r}: name one or more priors, e.g. 0,1,2")
    claim_out(args)
    start = time.perf_counter()
    with scenario_errors(scenario):
        document = run_ideal(scenario, args.out, teacher_sets=sets, tasks=tasks, config=config, bonuses=bonuses,
                             cache_dir=None if args.no_cache else DEFAULT_CACHE, workers=args.workers,
                             ray_address=args.ray, progress=print)
    for n in (2, 3):
        print(f"\nheld-out score of the ideal observer at n = {n} (likelihood, any-bonus):")
        print(ideal_table(document, n))
    print(f"\nwrote {args.out}/ideal.json in {time.perf_counter() - start:.0f} s")
    return 0


def generalisation_table(document: dict) -> str:
    """The held-out scores as a markdown table: task x teacher set x mode, a column per n."""
    lines = ["| task | teachers | mode | held-out score at n = 1, 2, 3, 5, 10, all (n) | demonstrations kept / dropped |",
             "|---|---|---|---|---|"]
    for task, by_set in document["tasks"].items():
        for name, row in by_set.items():
            for mode in ("grounded", "continuous"):
                if row["n"]:
                    cells = " / ".join(f"{v:.2f}" for v in row[mode])
                    cells += f" (n = {', '.join(str(n) for n in row['n'])})"
                else:
                    reason = next(iter(row.get("dropped_reasons") or {}), "none was recorded")
                    cells = f"no usable demonstration (most often: {reason})"
                lines.append(f"| {task} | {name} | {mode} | {cells} | {row['demonstrations']} / {row['dropped']} |")
    return "\n".join(lines)
