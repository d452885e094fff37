"""The layering rule: perception's state types <- learning (numpy/scipy) <- executor (Drake)."""

import pathlib
import re
import subprocess
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]


def _modules_loaded_by(statement: str) -> set[str]:
    code = f"{statement}; import sys; print(' '.join(sorted(sys.modules)))"
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True, cwd=ROOT)
    return set(out.stdout.split())


def test_learning_and_state_types_load_neither_drake_nor_opencv():
    loaded = _modules_loaded_by(
        "import learning, learning.synthetic, perception, perception.state, perception.camera"
    )
    assert "learning.model" in loaded and "perception.state" in loaded
    assert not {m for m in loaded if m.split(".")[0] in {"pydrake", "cv2", "executor", "ompl", "ruckig"}}


def test_no_lower_layer_imports_a_higher_one():
    rules = {"perception": ("pydrake", "executor", "learning"), "learning": ("pydrake", "cv2", "executor")}
    bad = []
    for package, banned in rules.items():
        for path in (ROOT / package).rglob("*.py"):
            for n, line in enumerate(path.read_text().splitlines(), 1):
                if re.match(rf"\s*(import|from)\s+({'|'.join(banned)})\b", line):
                    bad.append(f"{path.relative_to(ROOT)}:{n}: {line.strip()}")
    assert not bad, "layering violations:\n" + "\n".join(bad)

