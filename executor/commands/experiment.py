"""`grounded experiment`: the paper's experiment, re-run in simulation."""

import argparse

PROTOCOLS = {
    "paper": "five teachers x eight demonstrations of T1-T5, 20 orderings, 20 held-out scenes per task",
    "small": "two teachers x four demonstrations, 5 orderings, 2 held-out scenes per task (a quick check)",
    "generalisation": "the suite's tasks (and T3-T5) learned from n = 1, 2, 3, 5, 10, all demonstrations of the "
    "default teachers and of --teachers-file's, grounded and continuous, scored on 25 held-out scenes",
}


def register(subparsers: argparse._SubParsersAction) -> None:
    from executor.commands import options

    parser = subparsers.add_parser(
        "experiment",
        help="re-run the paper's experiment: Table I, the learning curves, the concepts",
        description=(
            "paper, small: five simulated teachers demonstrate T1-T5; T1 and T2 ground a concept library; "
            "T3-T5 are learned with and without it. Writes results.json (table1, learning_curve, concepts, "
            "heldout), table1.md (the paper's Table I beside ours), fig5_learning_curve.png, "
            "fig4_concepts.png and concepts.json. "
            "generalisation: every task of the scenario that names transfer_from tasks (default scenario: "
            "scenarios/generalisation.scenario.yaml, T3-T11) is learned from the first n demonstrations of "
            "--orderings random orderings, with the library its transfer_from tasks ground (taught by the "
            "default teachers) and without, for the default teachers and for --teachers-file's (default: "
            "scenarios/unusual_teachers.yaml); every goal is scored on fresh scenes. Writes "
            "generalisation.json and generalisation.png. "
            "Demonstrations are cached (.cache/), so a second run does not re-render."
        ),
        epilog="protocols:\n" + "\n".join(f"  {k:6s} {v}" for k, v in PROTOCOLS.items())
        + "\nexamples:\n  grounded experiment paper --out runs/paper"
        + "\n  grounded experiment generalisation --out runs/gen --workers 2"
        + "\n  grounded experiment generalisation --out runs/gen --tasks T6,T7 --orderings 3",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("protocol", choices=sorted(PROTOCOLS), help="which protocol to run")
    options.add_out(parser)
    options.add_scenario(parser)
    options.add_seed(parser, "demonstrations, orderings and held-out scenes")
    options.add_teachers(parser)
    parser.add_argument("--orderings", type=int, default=None,
                        help="random orderings per learning curve (paper: 20; generalisation: 5)")
    parser.add_argument("--tasks", default=None, metavar="T6,T7,...",
                        help="generalisation: the tasks to measure (default: every task with transfer_from)")
    parser.add_argument("--heldout-scenes", type=int, default=None, help="fresh scenes per task for held-out accuracy")
    parser.add_argument("--no-cache", action="store_true", help="record every demonstration again")
    options.add_parallel(parser)
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    import dataclasses
    import time
    from pathlib import Path

    from executor.cli import UserError
    from executor.experiment import ExperimentConfig, run_experiment
    from executor.recording import DEFAULT_CACHE
    from executor.scenario import load_scenario
    from executor.teachers import load_teachers

    if args.protocol == "generalisation":
        return run_generalisation_command(args)
    if args.tasks is not None:
        raise UserError("--tasks is for the generalisation protocol")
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
    start = time.perf_counter()
    try:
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
        fmt = lambda v: " -  " if v is None else f"{v:.2f}"
        print(f"  {task} ({h['goal_used']:10s}, {h['objects']} objects): {fmt(h['criteria_precision'])} "
              f"{fmt(h['criteria_recall'])}  {fmt(h['goal_precision'])} {fmt(h['goal_recall'])}")
    print(f"\nwrote {out}/results.json, table1.md, fig5_learning_curve.png, fig4_concepts.png, concepts.json "
          f"in {time.perf_counter() - start:.0f} s")
    return 0


def run_generalisation_command(args: argparse.Namespace) -> int:
    """`grounded experiment generalisation`: the suite's table, figure and JSON."""
    import dataclasses
    import time
    from pathlib import Path

    from executor.cli import UserError
    from executor.generalisation import GeneralisationConfig, run_generalisation
    from executor.recording import DEFAULT_CACHE
    from executor.scenario import SCENARIOS_DIR, load_scenario
    from executor.teachers import load_teachers

    scenario = load_scenario(args.scenario or SCENARIOS_DIR / "generalisation.scenario.yaml")
    extra = Path(args.teachers_file) if args.teachers_file else SCENARIOS_DIR / "unusual_teachers.yaml"
    sets = {"default": load_teachers(None), extra.name.split(".")[0]: load_teachers(extra)}
    if len(sets) < 2:
        raise UserError(f"--teachers-file {extra}: its name is the default set's; rename the file")
    if args.teachers is not None:
        raise UserError("--teachers is for the paper protocol; the generalisation protocol uses every teacher of each set")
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
    start = time.perf_counter()
    document = run_generalisation(scenario, args.out, teacher_sets=sets, tasks=tasks, config=config,
                                  cache_dir=None if args.no_cache else DEFAULT_CACHE, workers=args.workers,
                                  ray_address=args.ray, progress=print)
    print()
    print(generalisation_table(document))
    print(f"\nwrote {args.out}/generalisation.json and generalisation.png in {time.perf_counter() - start:.0f} s")
    return 0


def generalisation_table(document: dict) -> str:
    """The held-out scores as a markdown table: task x teacher set x mode, a column per n."""
    lines = ["| task | teachers | mode | held-out score at n = 1, 2, 3, 5, 10, all (n) | demonstrations kept / dropped |",
             "|---|---|---|---|---|"]
    for task, by_set in document["tasks"].items():
        for name, row in by_set.items():
            for mode in ("grounded", "continuous"):
                cells = " / ".join(f"{v:.2f}" for v in row[mode])
                ns = ", ".join(str(n) for n in row["n"])
                lines.append(f"| {task} | {name} | {mode} | {cells} (n = {ns}) | {row['demonstrations']} / {row['dropped']} |")
    return "\n".join(lines)
