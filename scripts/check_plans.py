"""Check in two minutes that planning still decides exactly as a recorded reference does.

`scripts/check_behaviour.py` compares whole evaluations (half an hour). This compares the
first pick-and-place of the bench's scenes (`make bench --only planning`: the scenes
`grounded evaluate` draws, the goal it teaches by default) of each of T1-T5: the arm, the
target, the turn, whether it is a relay, the motion's duration and a hash of its timed
trajectory. A change meant to make planning faster without changing a choice must leave
them identical; the planning times are printed beside them, not compared.

Usage:
    python scripts/check_plans.py record REF.json [--scenes 8]   # write the reference
    python scripts/check_plans.py check REF.json                 # compare; exit 1 on any difference

To record at another revision, run this file from a worktree of it on PYTHONPATH (it needs
only `Bench.first_plans` and `plan_pick_place`, which older revisions have too):
    git worktree add --detach /tmp/ref REV
    PYTHONPATH=/tmp/ref GROUNDED_CACHE=$PWD/.cache python scripts/check_plans.py record REF.json
"""

import argparse
import hashlib
import json
import statistics
import sys
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from check_behaviour import MAX_SHOWN, TASKS, differences  # noqa: E402

DEFAULT_SCENES = 8


def first_plans(scenes: int) -> tuple[dict[str, list[Any]], dict[str, float]]:
    """Per task, the first plan of each scene with work, in seed order (None where planning
    failed), and the median planning time (s)."""
    import executor.execution.plan as plan_module
    from executor.experiments.bench_workload import Bench

    planned: list[dict[str, Any]] = []
    plan_pick_place = plan_module.plan_pick_place

    def recorded(*args: Any, **kwargs: Any) -> Any:
        plan = plan_pick_place(*args, **kwargs)
        q = np.ascontiguousarray(np.round(plan.motion.path.q, 9))
        planned.append({"arm": plan.arm, "target": [round(float(x), 6) for x in plan.target],
                        "turn": round(float(plan.turn), 6), "relay": bool(plan.relay),
                        "duration": round(float(plan.motion.duration), 6),
                        "trajectory": hashlib.sha256(q.tobytes()).hexdigest()[:16]})
        return plan

    # `Bench.first_plans` imports the planner when it runs, so it plans through `recorded`.
    plan_module.plan_pick_place = recorded
    bench = Bench(repeats=scenes)
    plans: dict[str, list[Any]] = {}
    medians: dict[str, float] = {}
    try:
        for task in TASKS:
            seconds = bench.first_plans(task)
            done = iter(planned)
            plans[task] = [None if s is None else next(done) for s in seconds]
            planned.clear()
            times = [s for s in seconds if s is not None]
            medians[task] = statistics.median(times) if times else float("nan")
    finally:
        plan_module.plan_pick_place = plan_pick_place
    return plans, medians


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("mode", choices=("record", "check"))
    parser.add_argument("reference", type=Path, help="the reference file (keep it outside git)")
    parser.add_argument("--scenes", type=int, default=None,
                        help=f"record: scenes a task (default {DEFAULT_SCENES}); check: the reference's")
    args = parser.parse_args()
    if args.mode == "record":
        scenes = DEFAULT_SCENES if args.scenes is None else args.scenes
        if scenes < 1:
            raise SystemExit(f"--scenes {scenes!r} must be >= 1")
        plans, medians = first_plans(scenes)
        args.reference.write_text(json.dumps({"scenes": scenes, "plans": plans}, indent=1))
        print(f"recorded {args.reference}; planning medians (s): "
              + ", ".join(f"{t} {m:.3f}" for t, m in medians.items()))
        return 0
    if not args.reference.exists():
        raise SystemExit(f"no reference {args.reference}: run 'record {args.reference}' first")
    reference = json.loads(args.reference.read_text())
    if args.scenes is not None and args.scenes != reference["scenes"]:
        raise SystemExit(f"--scenes {args.scenes} differs from the reference's {reference['scenes']}")
    plans, medians = first_plans(reference["scenes"])
    found = differences(reference["plans"], plans)
    for line in found[:MAX_SHOWN]:
        print(f"    {line}")
    total = sum(len(v) for v in plans.values())
    print(f"{'identical' if not found else f'DIFFERS at {len(found)} keys'}: {total} first plans of "
          f"{reference['scenes']} scenes a task; planning medians (s): "
          + ", ".join(f"{t} {m:.3f}" for t, m in medians.items()))
    return 1 if found else 0


if __name__ == "__main__":
    sys.exit(main())
