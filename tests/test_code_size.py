"""Small modules and classes: no module of the product over 600 lines, no class over 300.

A longer one needs a stated reason in `ALLOWED` (path, or path::Class, -> why).
"""

import ast
import pathlib

ROOT = pathlib.Path(__file__).resolve().parents[1]
PACKAGES = ("perception", "learning", "executor")
MAX_MODULE_LINES = 600
MAX_CLASS_LINES = 300
# The executor has none (issue 19 split it); learning's and perception's were outside that
# restructuring, and other issues were changing them at the time.
_NOT_YET_SPLIT = "outside the executor's restructuring (issue 19): to be split on its own"
ALLOWED: dict[str, str] = {
    "learning/concepts.py": _NOT_YET_SPLIT,
    "learning/concepts.py::ConceptLibrary": _NOT_YET_SPLIT,
    "learning/learner.py": _NOT_YET_SPLIT,
    "learning/learner.py::GoalLearner": _NOT_YET_SPLIT,
    "perception/calibration.py::Calibration": _NOT_YET_SPLIT,
    "perception/pipeline.py::Perceiver": _NOT_YET_SPLIT,
    "learning/questions.py": _NOT_YET_SPLIT,
    "learning/questions.py::HypothesisSpace": _NOT_YET_SPLIT,
}


def _sources() -> list[pathlib.Path]:
    return [p for package in PACKAGES for p in sorted((ROOT / package).rglob("*.py"))]


def test_no_module_is_over_600_lines():
    long = []
    for path in _sources():
        lines = len(path.read_text().splitlines())
        name = str(path.relative_to(ROOT))
        if lines > MAX_MODULE_LINES and name not in ALLOWED:
            long.append(f"{name}: {lines} lines")
    assert not long, f"modules over {MAX_MODULE_LINES} lines:\n" + "\n".join(long)


def test_no_class_is_over_300_lines():
    long = []
    for path in _sources():
        name = str(path.relative_to(ROOT))
        for node in ast.walk(ast.parse(path.read_text(), filename=name)):
            if isinstance(node, ast.ClassDef):
                lines = node.end_lineno - node.lineno + 1
                if lines > MAX_CLASS_LINES and f"{name}::{node.name}" not in ALLOWED:
                    long.append(f"{name}::{node.name}: {lines} lines")
    assert not long, f"classes over {MAX_CLASS_LINES} lines:\n" + "\n".join(long)
