"""Check that the executor still behaves exactly as a recorded reference does.

For each of the paper's tasks T1-T5 it runs

    grounded evaluate --task T --scenes 5 --seed 0 --workers 2 --out DIR/T

(goals taught on the spot, the product's defaults) and compares each evaluation.json with the
reference's, the wall-clock figures left out (`executor.experiments.evaluation.without_timing`). Every run is
seeded, so a restructuring that changes no behaviour gives identical documents however loaded the
machine is.

Usage:
    python scripts/check_behaviour.py record REF_DIR   # write the reference
    python scripts/check_behaviour.py check REF_DIR    # compare; exit 1 on any difference

Run it from the checkout to test (the `grounded` command and `executor` must be that checkout's).
"""

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

TASKS = ("T1", "T2", "T3", "T4", "T5")
EVALUATE = ("--scenes", "5", "--seed", "0", "--workers", "2")
# How many differing keys to print per task before giving up on listing them.
MAX_SHOWN = 10


def _grounded() -> list[str]:
    """The `grounded` command of this interpreter's environment, as an argument list."""
    beside = Path(sys.executable).with_name("grounded")
    return [str(beside)] if beside.exists() else [sys.executable, "-m", "executor.cli"]


def evaluate(task: str, out: Path) -> dict[str, Any]:
    """Run `grounded evaluate` for one task into `out` (which must not exist) and read its document."""
    command = [*_grounded(), "evaluate", "--task", task, *EVALUATE, "--out", str(out)]
    print("$", " ".join(command), flush=True)
    done = subprocess.run(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    # 1 means the task ran and not every object was done: a result, not an error.
    if done.returncode not in (0, 1):
        print(done.stdout, file=sys.stderr)
        raise SystemExit(f"grounded evaluate --task {task} exited with {done.returncode}")
    return json.loads((out / "evaluation.json").read_text())


def comparable(document: dict[str, Any]) -> dict[str, Any]:
    """What must be identical between two runs of the same seeds: the document without its
    wall-clock figures and without the path of the scenario file (which names the checkout)."""
    from executor.experiments.evaluation import without_timing

    return {k: v for k, v in without_timing(document).items() if k != "scenario"}


def differences(reference: Any, actual: Any, where: str = "") -> list[str]:
    """Paths (`reports[2].objects[0].verdict`) at which two JSON values differ, in document order."""
    if isinstance(reference, dict) and isinstance(actual, dict):
        found = []
        for key in list(reference) + [k for k in actual if k not in reference]:
            path = f"{where}.{key}" if where else str(key)
            if key not in reference or key not in actual:
                found.append(f"{path}: only in the {'reference' if key in reference else 'new run'}")
            else:
                found += differences(reference[key], actual[key], path)
        return found
    if isinstance(reference, list) and isinstance(actual, list):
        found = []
        if len(reference) != len(actual):
            found.append(f"{where}: {len(reference)} items in the reference, {len(actual)} now")
        for k, (a, b) in enumerate(zip(reference, actual)):
            found += differences(a, b, f"{where}[{k}]")
        return found
    return [] if reference == actual else [f"{where}: {reference!r} -> {actual!r}"]


def record(reference_dir: Path) -> int:
    """Write every task's comparable document into reference_dir/T.json."""
    reference_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="check_behaviour_") as scratch:
        for task in TASKS:
            document = comparable(evaluate(task, Path(scratch) / task))
            (reference_dir / f"{task}.json").write_text(json.dumps(document, indent=1, sort_keys=True))
            print(f"{task}: recorded {reference_dir / f'{task}.json'}", flush=True)
    return 0


def check(reference_dir: Path, keep: Path | None) -> int:
    """Compare every task's new run with the reference; 1 if any differs."""
    scratch = Path(tempfile.mkdtemp(prefix="check_behaviour_"))
    differing = 0
    try:
        for task in TASKS:
            path = reference_dir / f"{task}.json"
            if not path.exists():
                raise SystemExit(f"no reference {path}: run 'record {reference_dir}' first")
            # The reference is filtered again, in case `without_timing` has learned of more
            # wall-clock fields since it was recorded.
            reference = comparable(json.loads(path.read_text()))
            found = differences(reference, comparable(evaluate(task, scratch / task)))
            if found:
                differing += 1
                print(f"{task}: DIFFERS at {len(found)} keys, first:")
                for line in found[:MAX_SHOWN]:
                    print(f"    {line}")
            else:
                print(f"{task}: identical", flush=True)
        if keep is not None:
            shutil.copytree(scratch, keep, dirs_exist_ok=True)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    print(f"{len(TASKS) - differing} of {len(TASKS)} tasks identical to {reference_dir}")
    return 1 if differing else 0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("mode", choices=("record", "check"))
    parser.add_argument("reference", type=Path, help="the reference folder (keep it outside git)")
    parser.add_argument("--keep", type=Path, help="check: copy the new runs' folders here")
    args = parser.parse_args()
    return record(args.reference) if args.mode == "record" else check(args.reference, args.keep)


if __name__ == "__main__":
    sys.exit(main())
