"""The layering rules, read from every module's imports (`ast`, lazy imports included).

Between the packages: perception's state types <- learning (numpy/scipy) <- executor
(Drake). Inside the executor, its rooms: world <- motion <- execution <- experiments <-
commands <- cli, with teaching beside execution (on the world alone); a few base modules
that every room may use and that use no room. And no import cycle anywhere.
"""

import ast
import pathlib
import subprocess
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]
PACKAGES = ("perception", "learning", "executor")

# What each package may import besides itself and the standard or third-party libraries.
PACKAGE_RULES = {
    "perception": {"banned": {"pydrake", "executor", "learning"}},
    "learning": {"banned": {"pydrake", "cv2", "executor"}},
}
# The executor's rooms and the rooms each may import (besides itself and BASE).
ROOMS = {
    "world": set(),
    "motion": {"world"},
    "teaching": {"world"},
    "execution": {"world", "motion"},
    "experiments": {"world", "motion", "teaching", "execution"},
    "commands": {"world", "motion", "teaching", "execution", "experiments"},
    "cli": {"commands"},
}
# Modules every room may import; they import no room.
BASE = {"executor", "executor.parallel", "executor.progress"}


def _module_name(path: pathlib.Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _modules() -> dict[str, pathlib.Path]:
    return {_module_name(p): p for package in PACKAGES for p in sorted((ROOT / package).rglob("*.py"))}


def _imports(path: pathlib.Path) -> list[tuple[int, str]]:
    """(line, dotted name) of every absolute import in the file, at any depth; for
    `from a.b import c` both a.b and a.b.c (c may be a module)."""
    found = []
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            found.append((node.lineno, node.module))
            found += [(node.lineno, f"{node.module}.{alias.name}") for alias in node.names]
    return found


def _room(module: str) -> str | None:
    """The executor room a module of the executor lives in ("cli" for executor.cli), None
    for a base module."""
    if module in BASE:
        return None
    return module.split(".")[1]


def _graph() -> dict[str, set[str]]:
    """Module -> the project's modules it imports."""
    modules = _modules()
    return {m: {name for _, name in _imports(p) if name in modules and name != m} for m, p in modules.items()}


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


def test_no_lower_package_imports_a_higher_one():
    bad = []
    for module, path in _modules().items():
        banned = PACKAGE_RULES.get(module.split(".")[0], {}).get("banned", set())
        for line, name in _imports(path):
            if name.split(".")[0] in banned:
                bad.append(f"{path.relative_to(ROOT)}:{line}: imports {name}")
    assert not bad, "layering violations:\n" + "\n".join(bad)


def test_every_executor_module_lives_in_a_room_or_is_a_base_module():
    strays = [m for m in _modules() if m.startswith("executor") and m not in BASE and _room(m) not in ROOMS]
    assert not strays, f"modules in no room of {sorted(ROOMS)} (move them into one): {strays}"


def test_no_room_of_the_executor_imports_a_higher_or_a_neighbouring_room():
    bad = []
    modules = _modules()
    for module, path in modules.items():
        if not module.startswith("executor"):
            continue
        room = _room(module)
        for line, name in _imports(path):
            if name not in modules or not name.startswith("executor") or name in BASE:
                continue
            other = _room(name)
            allowed = {room} | ROOMS.get(room, set()) if room is not None else set()
            if other not in allowed:
                where = "a base module" if room is None else f"room {room}"
                bad.append(f"{path.relative_to(ROOT)}:{line}: {where} imports {name} (room {other})")
    assert not bad, "room layering violations:\n" + "\n".join(sorted(set(bad)))


def test_no_import_cycle():
    graph = _graph()
    # Tarjan's strongly connected components; any with more than one module is a cycle.
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    cycles: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                cycles.append(sorted(component))

    for module in sorted(graph):
        if module not in index:
            visit(module)
    assert not cycles, "import cycles:\n" + "\n".join(" <-> ".join(c) for c in cycles)
