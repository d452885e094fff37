"""`grounded concepts`: look at and curate a concept library file."""

import argparse


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "concepts",
        help="list, show, label, prune a concept library, or print its hierarchy",
        description="Work on a concept library file (written by 'grounded teach', 'demo' or 'experiment').",
        epilog=(
            "examples:\n"
            "  grounded concepts list --library runs/demo/concepts.json\n"
            "  grounded concepts show c9 --library runs/demo/concepts.json\n"
            "  grounded concepts label c9 'on the shelf' --library runs/demo/concepts.json\n"
            "  grounded concepts prune --threshold 0.2 --library runs/demo/concepts.json\n"
            "  grounded concepts tree --library runs/demo/concepts.json"
        ),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    actions = parser.add_subparsers(dest="action", metavar="ACTION", required=True)
    for name, help_text in (
        ("list", "one line per concept"),
        ("show", "one concept in full"),
        ("label", "give a concept a name"),
        ("prune", "remove concepts that barely constrain"),
        ("tree", "the hierarchy by containment"),
    ):
        sub = actions.add_parser(name, help=help_text, description=help_text)
        sub.add_argument("--library", required=True, metavar="FILE", help="the concept library JSON")
        if name in ("show", "label"):
            sub.add_argument("id", help="the concept's id, e.g. c9")
        if name == "label":
            sub.add_argument("name", help="the label, e.g. 'on the shelf'")
        if name == "prune":
            sub.add_argument("--threshold", type=float, default=None,
                             help="remove concepts rejecting less than this share of observed values (default 0.2)")
            sub.add_argument("--dry-run", action="store_true", help="only list what would be removed")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from executor.commands.usage import UserError
    from learning.concepts import DEFAULT_UNINFORMATIVE, Concept, ConceptLibrary

    def line(library: ConceptLibrary, c: Concept) -> str:
        info = library.informativeness(c)
        shown = "-" if info is None else f"{info:.2f}"
        return (f"{c.id:5s} {c.base_percept:15s} {c.name!r:30s} from {c.task} ({c.role}, {c.n_demonstrations} demos)"
                f"  informativeness {shown}")

    if args.action == "label":
        # Read, changed and written back under the library's lock, so that a teach or
        # another label at the same time loses nothing.
        with ConceptLibrary.editing(args.library, percepts=None) as library:
            try:
                library.label(args.id, args.name)
            except KeyError as err:
                raise UserError(str(err.args[0])) from None
            except ValueError as err:
                raise UserError(str(err)) from None
        print(f"labelled {args.id} {args.name!r} in {args.library}")
        return 0
    if args.action == "prune":
        threshold = DEFAULT_UNINFORMATIVE if args.threshold is None else args.threshold
        if not 0.0 <= threshold <= 1.0:
            raise UserError(f"--threshold {threshold!r} must be between 0 and 1")
        if args.dry_run:
            library = ConceptLibrary.load(args.library, percepts=None)
            doomed = library.uninformative(threshold)
        else:
            # What to remove is decided on the file as it is under the lock (a teach may
            # have added concepts and observed values a moment ago).
            with ConceptLibrary.editing(args.library, percepts=None) as library:
                doomed = library.uninformative(threshold)
                shown = [line(library, c) for c in doomed]
                library.prune(threshold)
        for k, c in enumerate(doomed):
            print(("would remove " + line(library, c)) if args.dry_run else ("removed " + shown[k]))
        if not doomed:
            print(f"no concept rejects less than {threshold:.0%} of the observed values")
        return 0
    library = ConceptLibrary.load(args.library, percepts=None)
    if args.action == "list":
        if not len(library):
            print("the library holds no concepts yet")
        for c in library:
            print(line(library, c))
        return 0
    if args.action == "tree":
        print("\n".join(library.tree_lines()) or "the library holds no concepts yet")
        return 0
    try:
        concept = library[args.id]
    except KeyError as err:
        raise UserError(str(err.args[0])) from None
    m = concept.model
    print(line(library, concept))
    print(f"  label {concept.label!r}, automatic label {concept.auto_label!r}")
    print(f"  teachers {', '.join(concept.teachers) or '-'}; used by {', '.join(concept.used_by) or '-'}")
    print(f"  prototype {m.mean_.round(4).tolist()}")
    print(f"  tau       {m.tau_.round(4).tolist()}  (c = {m.c}, sigma floor {m.sigma_floor:.4g})")
    print(f"  generalisations: {', '.join(p.id for p in library.parents(concept)) or '-'}")
    return 0
