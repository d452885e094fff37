"""`make bench`: timing of the whole chain, each figure a median over repeated runs.

Run on demand (not part of the tests): `make bench` or `python -m executor.bench`.
Writes bench.json (or --out) and prints a table.
"""

import argparse
import json
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

from perception.files import write_json_atomic


def median_seconds(fn: Callable[[], object], *, repeats: int, warmup: int = 1) -> float:
    """Median wall time of `fn` over `repeats` runs, after `warmup` untimed runs."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def bench_learning(repeats: int) -> dict[str, float]:
    """Learning one task from 40 demonstrations (7 base percepts, hue 16-D), with and without
    a library, and a 20-ordering learning curve over 40 demonstrations."""
    from learning import ConceptLibrary, GoalLearner, analyse_demonstrations, learning_curve
    from learning.synthetic import make_demonstrations

    library = ConceptLibrary()
    for task in ("T1", "T2"):
        GoalLearner().fit(make_demonstrations(task, seed=1)).ground(library)
    demos = make_demonstrations("T5", seed=2)
    assert len(demos) == 40
    analyses = analyse_demonstrations(demos)
    return {
        "learn_40_demos_ms": 1e3 * median_seconds(lambda: GoalLearner().fit(demos), repeats=repeats * 10),
        "learn_40_demos_with_library_ms": 1e3
        * median_seconds(lambda: GoalLearner(library=library).fit(demos), repeats=repeats * 10),
        "learn_40_analysed_demos_ms": 1e3 * median_seconds(lambda: GoalLearner().fit(analyses), repeats=repeats * 10),
        "learning_curve_20_orderings_40_demos_s": median_seconds(
            lambda: learning_curve(analyses, orderings=20), repeats=repeats
        ),
        "learning_curve_20_orderings_40_demos_with_library_s": median_seconds(
            lambda: learning_curve(analyses, library=library, orderings=20), repeats=repeats
        ),
    }


SECTIONS = {"learning": bench_learning}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m executor.bench", description=__doc__)
    parser.add_argument("--only", choices=sorted(SECTIONS), action="append", help="run only these sections")
    parser.add_argument("--repeats", type=int, default=5, help="timed runs per figure (default 5)")
    parser.add_argument("--out", type=Path, default=Path("bench.json"), help="where to write the figures")
    args = parser.parse_args(argv)
    results: dict[str, dict[str, float]] = {}
    for name in args.only or list(SECTIONS):
        print(f"bench: {name} ...", file=sys.stderr, flush=True)
        results[name] = SECTIONS[name](args.repeats)
    width = max(len(k) for section in results.values() for k in section)
    for name, figures in results.items():
        print(f"\n{name} (medians)")
        for key, value in figures.items():
            print(f"  {key:<{width}}  {value:10.4g}")
    write_json_atomic(args.out, results)
    print(f"\nwrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
