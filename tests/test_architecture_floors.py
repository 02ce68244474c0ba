"""The floors of the house only look down (ARCHITECTURE.md): every import of every module, read from the sources
with `ast` (nothing is imported, lazy imports inside functions count too), goes to its own floor or one below;
the two engines never import each other; the statistics are engine-blind."""
import ast
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).parent.parent

# The floors, lowest first. A module is placed by its full name or by its package (a name ending in ".").
FLOORS = {
    "ground": ["granval", "granval.schema", "granval.scene", "granval.physics", "granval.effects",
               "granval.generators", "granval.limits", "granval.overrides", "granval.integrity",
               "granval.trajectory", "granval.xdmf", "granval.readers", "granval.scenes"],
    "engines": ["granval.solver.", "granval.liggghts_inputs."],
    "above": ["granval.protocol", "granval.bench", "granval.accuracy", "granval.verify", "granval.cost",
              "granval.snapshot", "granval.comparison."],
    "top": ["granval.reports.", "granval.cli"],
}
ENGINES = ("granval.solver", "granval.liggghts_inputs")


def modules() -> dict[str, Path]:
    """Every module of the installed packages, by name, from pyproject's package-dir mapping."""
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    found = {}
    for package, folder in config["package-dir"].items():
        for path in sorted((ROOT / folder).glob("*.py")):
            found[package if path.stem == "__init__" else f"{package}.{path.stem}"] = path
    return found


def floor_of(name: str) -> int:
    for level, members in enumerate(FLOORS.values()):
        for member in members:
            if name == member or (member.endswith(".") and (name + ".").startswith(member)):
                return level
    raise LookupError(name)


def imports_of(source: str, name: str, known) -> set[str]:
    """The granval modules `source` (the module `name`) imports, anywhere in it."""
    package = name if name in ("granval", *ENGINES, "granval.comparison", "granval.reports") else \
        name.rpartition(".")[0]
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
    for engine, other in (ENGINES, ENGINES[::-1]):
        if name.startswith(engine):
            bad += [f"{name} imports the other engine's {m}" for m in sorted(imported) if m.startswith(other)]
    if name.startswith("granval.comparison"):
        bad += [f"{name} (statistics, engine-blind) imports {m}" for m in sorted(imported) if m.startswith(ENGINES)]
    return bad


def test_every_module_has_a_floor():
    assert len(modules()) > 40
    for name in modules():
        floor_of(name)   # LookupError names a module nobody placed: add it to FLOORS (and ARCHITECTURE.md)


def test_the_floors_only_look_down():
    known = modules()
    bad = [line for name, path in known.items() for line in offences(name, imports_of(path.read_text(), name, known))]
    assert not bad, "\n".join(bad)


@pytest.mark.parametrize("module,source,words", [
    ("granval.physics", "def f():\n    from granval.solver.engine import run_scene\n", ["ground", "engines"]),
    ("granval.liggghts_inputs.render", "from granval.solver.parameters import contact_parameters\n",
     ["other engine"]),
    ("granval.solver.engine", "from granval import protocol\n", ["engines", "above"]),
    ("granval.comparison.flow", "import granval.solver.checkpoint\n", ["engine-blind"]),
    ("granval.scene", "from .protocol import settle\n", ["ground", "above"]),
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
