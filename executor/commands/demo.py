"""`grounded demo`: the main job, on the embedded default scenario.

Teach T1 and T2 with the simulated teachers (grounding their models into concepts, as the
paper did), teach T5 from only 2 demonstrations with those concepts, execute T5 with the
humanoid in a new random scene, and write everything a person needs to look at.
"""

import argparse

# Recordings of T5 beyond the N asked for, used only when some are dropped.
T5_SPARE = 3


def register(subparsers: argparse._SubParsersAction) -> None:
    from executor.commands import options

    parser = subparsers.add_parser(
        "demo",
        help="teach T1 and T2, learn T5 from 2 demonstrations with their concepts, execute it",
        description=(
            "The whole loop on the default scenario: five simulated teachers demonstrate T1 (markers "
            "on the shelf) and T2 (green tea bags to the right), watched through the overhead camera; "
            "their goals are grounded into concepts; T5 (objects from the shelf to the left) is learned "
            "from 2 demonstrations with those concepts; the humanoid executes T5 in a new scene, and "
            "the result is graded and recorded as a replay."
        ),
        epilog=(
            "writes OUT/replay.html, report.json, goal_T1.json, goal_T2.json, goal_T5.json, the summaries, "
            "concepts.json and fig4_concepts.png (OUT defaults to runs/<timestamp>)\n"
            "example: grounded demo --seed 3 --out runs/demo\n"
            "         grounded demo --teachers 2 --demos 4 --out runs/quick   (T1 and T2 from fewer demonstrations)"
        ),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    options.add_scenario(parser)
    options.add_seed(parser)
    options.add_out(parser, required=False, default="runs/<timestamp>")
    parser.add_argument(
        "--t5-demos", type=int, default=2, metavar="N", help="demonstrations of T5 to learn from (default 2)"
    )
    options.add_teachers(parser)
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    import time

    from executor.commands.usage import EXIT_OK, EXIT_PARTIAL, UserError
    from executor.commands.execute import object_table
    from executor.experiments.evaluation import run_scene
    from executor.experiments.figures import concept_figure
    from executor.progress import progress_bar
    from executor.teaching.recording import Recorder
    from executor.commands.run_folder import claim_out
    from executor.world.scenario import load_scenario
    from executor.teaching.teachers import load_teachers
    from executor.teaching.teaching import teach_task, write_teaching
    from learning.concepts import ConceptLibrary

    if args.t5_demos < 1:
        raise UserError(f"--t5-demos {args.t5_demos} must be at least 1")
    start = time.perf_counter()
    scenario = load_scenario(args.scenario)
    for task in ("T1", "T2", "T5"):
        if task not in scenario.tasks:
            raise UserError(f"the demo teaches T1, T2 and T5, but the scenario has no {task}")
    teachers = load_teachers(args.teachers_file)
    names = None
    if args.teachers is not None:
        if not 1 <= args.teachers <= len(teachers.teachers):
            raise UserError(f"--teachers {args.teachers} must be between 1 and {len(teachers.teachers)}")
        names = [t.name for t in teachers.teachers[: args.teachers]]
    if args.demos is not None and args.demos < 1:
        raise UserError(f"--demos {args.demos} must be at least 1")
    out = claim_out(args)
    library = ConceptLibrary()
    recorder = Recorder.for_scenario(scenario)
    results = {}
    for task in ("T1", "T2"):
        with progress_bar(f"teaching {task}: {scenario.tasks[task].description}") as update:
            results[task] = teach_task(
                task, scenario=scenario, seed=args.seed, library=library, transfer=False, teachers=teachers,
                teacher_names=names, per_teacher=args.demos, recorder=recorder, progress=update,
            )
        write_teaching(results[task], out)
        r = results[task]
        print(f"{task}: learned from {r.goal.n_demonstrations} demonstrations, coverage {r.coverage:.0%}; "
              f"grounded {len(r.new_concepts)} concepts: " + ", ".join(sorted({c.name for c in r.new_concepts})))
    first = teachers.teachers[0].name
    with progress_bar(f"teaching T5 from {args.t5_demos} demonstrations by {first}") as update:
        # A few spare recordings: a teacher may find no free spot in a crowded scene, and
        # that demonstration is dropped; the goal is learned from the first N kept.
        results["T5"] = teach_task(
            "T5", scenario=scenario, seed=args.seed, library=library, teachers=teachers, teacher_names=[first],
            per_teacher=args.t5_demos + T5_SPARE, max_demonstrations=args.t5_demos, recorder=recorder,
            progress=update,
        )
    write_teaching(results["T5"], out)
    print(f"\n{results['T5'].learner.summary()}\n")
    library_path = library.save(out / "concepts.json")
    concept_figure(library, {t: results[t].dataset for t in ("T1", "T2")}, scenario, out / "fig4_concepts.png")

    goal = results["T5"].goal
    seed = args.seed + 1000
    with progress_bar("executing T5 in a new scene with the humanoid"):
        scene = run_scene(
            scenario, goal, "T5", seed=seed, out=out,
            extra={"goal": str(out / "goal_T5.json"), "library": str(library_path)},
        )
    report = scene.report
    print(f"\nExecution of T5 (seed {seed}): every object the task wants moved, selected by the goal or not")
    print("\n".join(object_table(report)))
    for d in report.disturbed:
        print(f"  disturbed: {d.name} moved {100 * d.moved_m:.1f} cm")
    print(f"\nOpen: {scene.replay_path}  (the replay, in any browser)")
    print(f"      {scene.report_path}")
    print(f"      {out / 'fig4_concepts.png'}  (the concepts)")
    print(f"      {out}/summary_T5.txt  (what T5 was learned from)")
    print(f"done in {time.perf_counter() - start:.0f} s")
    return EXIT_OK if report.succeeded else EXIT_PARTIAL
