"""The floors of the house only look down (ARCHITECTURE.md), and so do its folders: every import of every module,
read from the sources with `ast` (nothing is imported, lazy imports inside functions count too), goes to its own
floor or one below; the two engines never import each other; the statistics are engine-blind. A floor is made of
whole top-level folders (each a subpackage of granval through pyproject's package-dir), so a folder's modules all
lie on its floor, and the folders import each other without a loop."""
import ast
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).parent.parent

# The floors, lowest first, as the top-level folders that make them (pyproject's package-dir: granval/ is the
# package granval itself, solver/ is granval.solver, ...). A module's floor is its folder's.
FLOORS = {
    "ground": ["granval", "scenes"],
    "engines": ["solver", "liggghts_inputs", "lammps_inputs"],
    "above": ["protocol", "studies", "comparison"],
    "top": ["reports", "cli"],
}
ENGINES = ("granval.solver", "granval.liggghts_inputs", "granval.lammps_inputs")


def layout() -> dict[str, tuple[Path, str]]:
    """Every module of the installed packages, by name: its file and its top-level folder (pyproject's
    package-dir mapping)."""
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    found = {}
    for package, folder in config["package-dir"].items():
        for path in sorted((ROOT / folder).glob("*.py")):
            if path.stem != "__main__":   # `python -m granval.cli`'s two lines, never imported
                found[package if path.stem == "__init__" else f"{package}.{path.stem}"] = (path, folder)
    return found


def modules() -> dict[str, Path]:
    return {name: path for name, (path, _) in layout().items()}


def folder_of(name: str) -> str:
    return layout()[name][1]


def floor_of(name: str) -> int:
    folder = folder_of(name)
    for level, folders in enumerate(FLOORS.values()):
        if folder in folders:
            return level
    raise LookupError(f"{name}: its folder {folder}/ is on no floor")


def imports_of(source: str, name: str, known) -> set[str]:
    """The granval modules `source` (the module `name`) imports, anywhere in it."""
    package = name if name in known and known[name].name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parent = package.rsplit(".", node.level - 1)[0] if node.level > 1 else package
                base = f"{parent}.{base}" if base else parent
            # `from granval.solver import checkpoint` imports the module checkpoint
            found |= {f"{base}.{a.name}" if f"{base}.{a.name}" in known else base for a in node.names}
    return {m for m in found if m == "granval" or m.startswith("granval.")}


def offences(name: str, imported: set[str]) -> list[str]:
    own = floor_of(name)
    bad = [f"{name} ({list(FLOORS)[own]}) imports {m} ({list(FLOORS)[floor_of(m)]})"
           for m in sorted(imported) if floor_of(m) > own]
    for engine in ENGINES:
        if name.startswith(engine):
            others = tuple(e for e in ENGINES if e != engine)
            bad += [f"{name} imports another engine's {m}" for m in sorted(imported) if m.startswith(others)]
    if name.startswith("granval.comparison"):
        bad += [f"{name} (statistics, engine-blind) imports {m}" for m in sorted(imported) if m.startswith(ENGINES)]
    return bad


def folder_graph(known: dict[str, Path]) -> dict[str, set[str]]:
    """Which top-level folders each folder's modules import (a folder's imports of itself left out)."""
    graph = {}
    for name, path in known.items():
        here = folder_of(name)
        graph.setdefault(here, set()).update(
            folder_of(m) for m in imports_of(path.read_text(), name, known) if folder_of(m) != here)
    return graph


def a_loop(graph: dict[str, set[str]]) -> list[str]:
    """One cycle of `graph` as the folders around it (first repeated at the end), or [] when it has none."""
    state, path = {}, []

    def visit(node):
        state[node] = "open"
        path.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == "open":
                return path[path.index(nxt):] + [nxt]
            if nxt not in state and (found := visit(nxt)):
                return found
        state[node] = "done"
        path.pop()
        return []

    for node in sorted(graph):
        if node not in state and (found := visit(node)):
            return found
    return []


def test_every_module_has_a_floor():
    assert len(modules()) > 40
    for name in modules():
        floor_of(name)   # LookupError names a folder nobody placed: add it to FLOORS (and ARCHITECTURE.md)


def test_the_floors_only_look_down():
    known = modules()
    bad = [line for name, path in known.items() for line in offences(name, imports_of(path.read_text(), name, known))]
    assert not bad, "\n".join(bad)


def test_the_folders_only_look_down():
    """No folder loop: a folder imports only folders on its floor or below, and no two folders import each other,
    directly or around a ring (granval/ is the ground floor alone: it imports scenes/ at most)."""
    graph = folder_graph(modules())
    assert not a_loop(graph), " -> ".join(a_loop(graph))
    level = {folder: n for n, folders in enumerate(FLOORS.values()) for folder in folders}
    upward = [f"{a}/ ({list(FLOORS)[level[a]]}) imports {b}/ ({list(FLOORS)[level[b]]})"
              for a in sorted(graph) for b in sorted(graph[a]) if level[b] > level[a]]
    assert not upward, upward
    assert graph["granval"] <= set(FLOORS["ground"]), graph["granval"]


def test_a_loop_is_found():
    assert a_loop({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == ["a", "b", "c", "a"]
    assert a_loop({"a": {"b"}, "b": {"c"}, "c": set(), "d": {"a", "c"}}) == []


@pytest.mark.parametrize("module,source,words", [
    ("granval.physics", "def f():\n    from granval.solver.engine import run_scene\n", ["ground", "engines"]),
    ("granval.liggghts_inputs.render", "from granval.solver.parameters import contact_parameters\n",
     ["another engine"]),
    ("granval.lammps_inputs.runner", "from granval.liggghts_inputs.runner import wrap\n", ["another engine"]),
    ("granval.solver.engine", "from granval import protocol\n", ["engines", "above"]),
    ("granval.comparison.flow", "import granval.solver.checkpoint\n", ["engine-blind"]),
    ("granval.scene", "from .protocol import settle\n", ["ground", "above"]),
    ("granval.studies.bench", "from granval.cli import main\n", ["above", "top"]),
    ("granval.protocol", "from ..reports import html\n", ["above", "top"]),   # a package's own __init__
])
def test_a_look_up_is_named(module, source, words):
    """The check itself can fail: a lazy import, a relative import, `import a.b` each count."""
    found = offences(module, imports_of(source, module, modules()))
    assert found and all(any(w in line for line in found) for w in words), found


# A scene's own parts: a `dataclasses.replace` that sets one of them is a Scene -> Scene edit. (The settled bed's
# key hashes a view of the scene with text, preset, [statistics] and [hopper] blanked: not an edit, not listed.)
SCENE_PARTS = {"material", "contact", "time", "gravity", "planes", "segments", "box", "drag", "particles", "skin",
               "settle"}
EDITS = {"granval.overrides", "granval.scene"}   # the one module of edits, and the loader that builds a Scene


def scene_edits(source: str) -> list[int]:
    """Lines of `source` with a dataclasses.replace(...) (or replace(...)) that sets a part of a Scene."""
    lines = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Call) and getattr(node.func, "attr", getattr(node.func, "id", "")) == "replace" \
                and {k.arg for k in node.keywords} & SCENE_PARTS:
            lines.append(node.lineno)
    return lines


def test_every_scene_edit_lives_in_one_module():
    """Presets merge in the loader; overrides, the settling scene and the studies' cases are all granval.overrides."""
    assert scene_edits("import dataclasses\ns = dataclasses.replace(s, time=t)\n") == [2]
    found = {name: scene_edits(path.read_text()) for name, path in modules().items() if name not in EDITS}
    assert not {name: lines for name, lines in found.items() if lines}, "Scene -> Scene edits outside overrides.py"
