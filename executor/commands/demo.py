"""`grounded demo`: the main job on the embedded default scenario."""

import argparse


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "demo",
        help="teach, ground concepts and learn a task from few demonstrations",
        description=(
            "Teach T1 and T2 from demonstrations, ground their models into concepts, then learn "
            "T5 from 2 demonstrations with those concepts and print what was learned."
        ),
        epilog="example: grounded demo --seed 3",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of every random choice (default 0)")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from learning import ConceptLibrary, GoalLearner, coverage
    from learning.synthetic import make_demonstrations

    library = ConceptLibrary()
    print("Synthetic tabletop (numbers only): teaching T1 and T2, grounding their models.")
    for task in ("T1", "T2"):
        demos = make_demonstrations(task, seed=args.seed)
        learner = GoalLearner().fit(demos)
        new = learner.ground(library)
        print(f"\n{learner.summary()}\n  coverage {coverage(learner.goal_, demos):.0%}; grounded {len(new)} concepts")
    demos = make_demonstrations("T5", seed=args.seed + 1)
    learner = GoalLearner(library=library).fit(demos[:2])
    print(f"\nT5 from 2 demonstrations with the library:\n{learner.summary()}")
    print(f"  coverage of all {len(demos)} T5 demonstrations: {coverage(learner.goal_, demos):.0%}")
    print(f"\nConcept library ({len(library)} concepts):")
    for c in library:
        info = library.informativeness(c)
        print(f"  {c.id:4s} {c.base_percept:15s} from {c.task} {c.role:11s} informativeness {info:.2f}")
    return 0
