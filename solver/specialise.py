"""Compile-time specialisation: one copy of kernels.py per set of Effects, with the switches written in.

Numba treats module globals as constants, so each copy compiles to code without the disabled physics. The copies
live in a cache folder (GRANVAL_KERNEL_CACHE, default ~/.cache/granval/kernels) and their names hash the switches
and the source of the kernels and of every module they import (directly or through others): Numba's own cache
sees only the copy's file, so an edit of a law it calls must change the name, while an edit elsewhere (a guard, the
checkpoint code) leaves the compiled kernels valid and keeps them.
"""
from __future__ import annotations

import ast
import hashlib
import importlib.util
import os
import re
import sys
from functools import lru_cache
from pathlib import Path

from granval.effects import Effects
from granval.integrity import written_whole

HERE = Path(__file__).parent
PACKAGE = "granval.solver"
TEMPLATE = HERE / "kernels.py"
SWITCHES = re.compile(r"# --- switches.*?# --- end of switches ---", re.S)


class SpecialisationError(RuntimeError):
    """The kernels template cannot be specialised as written (its switches block is missing, repeated or other)."""


def cache_folder() -> Path:
    default = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "granval" / "kernels"
    return Path(os.environ.get("GRANVAL_KERNEL_CACHE", default))


def switches_of(effects: Effects) -> dict:
    return dict(TANGENTIAL=effects.tangential, VARIANT=effects.variant, INTEGRATOR=effects.integrator,
                ROTATION=effects.rotation, WALLS=effects.walls, PERIODIC=effects.periodic, DRAG=effects.drag,
                GRAVITY=effects.gravity, FIXED=effects.fixed_particles)


def specialised_source(template: str, switches: dict, where: str = "kernels.py") -> str:
    """The template with its one switches block replaced by `switches`; SpecialisationError unless the template
    has exactly one block and it assigns exactly these names (else a scene would silently run the template's)."""
    blocks = SWITCHES.findall(template)
    if len(blocks) != 1:
        raise SpecialisationError(f"{where}: expected exactly one switches block (from a line '# --- switches' to "
                                  f"'# --- end of switches ---'), found {len(blocks)}; the kernels cannot be "
                                  "specialised")
    names = re.findall(r"(?m)^([A-Z_][A-Z0-9_]*)\s*=", blocks[0])
    if sorted(names) != sorted(switches):
        raise SpecialisationError(f"{where}: its switches block sets {', '.join(names) or 'nothing'}; specialise.py "
                                  f"writes {', '.join(switches)} (they must be the same names, once each)")
    block = "# --- switches (written by specialise.py) ---\n" + "".join(
        f"{k} = {v!r}\n" for k, v in switches.items()) + "# --- end of switches ---"
    return SWITCHES.sub(lambda _: block, template)


def _module_file(name: str) -> Path | None:
    """The source file of module `name` (the solver's own from HERE, the rest of granval where it is installed)."""
    if name == PACKAGE or name.startswith(PACKAGE + "."):
        leaf = name.removeprefix(PACKAGE).removeprefix(".")
        path = HERE / (leaf.replace(".", "/") + ".py" if leaf else "__init__.py")
        return path if path.is_file() else None
    try:
        spec = importlib.util.find_spec(name)
    except (ImportError, ValueError):
        return None
    return Path(spec.origin) if spec is not None and spec.origin and spec.origin.endswith(".py") else None


def imported_modules(root: str, within: str | tuple[str, ...] = "granval",
                     skip: tuple[str, ...] = ()) -> list[str]:
    """`root` (a solver module's name, e.g. "kernels") and every module under the package `within` it imports,
    directly or through others, at the top or inside functions (read from the sources, nothing is imported);
    `within` may name several packages or modules; modules in `skip` are neither listed nor followed. Sorted names."""
    within = (within,) if isinstance(within, str) else within
    start = f"{PACKAGE}.{root}"
    seen, todo = set(), [start]
    while todo:
        name = todo.pop()
        if name in seen or name.removeprefix(PACKAGE + ".") in skip or _module_file(name) is None:
            continue
        seen.add(name)
        package = name if _module_file(name).name == "__init__.py" else name.rpartition(".")[0]
        for node in ast.walk(ast.parse(_module_file(name).read_text(), str(_module_file(name)))):
            if isinstance(node, ast.Import):
                found = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    parent = package.rsplit(".", node.level - 1)[0] if node.level > 1 else package
                    base = f"{parent}.{base}" if base else parent
                found = [base] + [f"{base}.{a.name}" for a in node.names]   # `from pkg import module` too
            else:
                continue
            todo += [m for m in found if any(m == w or m.startswith(w + ".") for w in within)]
    return sorted(seen)


def source_digest(root: str, within: str | tuple[str, ...] = "granval", skip: tuple[str, ...] = ()) -> str:
    """SHA-256 (12 hex digits) of the sources of `imported_modules(root, within, skip)`, each with its name."""
    h = hashlib.sha256()
    for name in imported_modules(root, within, skip):
        h.update(name.encode() + b"\0")
        h.update(_module_file(name).read_bytes())
    return h.hexdigest()[:12]


def kernels_key(switches: dict) -> str:
    """What compiled kernels depend on: the switches, the template and the modules it imports."""
    h = hashlib.sha256(repr(sorted(switches.items())).encode())
    h.update(source_digest("kernels").encode())
    return h.hexdigest()[:12]


# The engine-neutral modules of the ground floor whose numbers the Numba engine steps with (dt, masses, dampings,
# which effects): their source belongs to the engine's code as much as solver/'s own.
GROUND_PHYSICS = ("granval.physics", "granval.effects")


def _solver_digest() -> str:
    """Every solver source file and the ground floor's physics: what a checkpoint resumes under (checkpoint.py)."""
    h = hashlib.sha256()
    for path in sorted(HERE.glob("*.py")):
        h.update(path.name.encode())
        h.update(path.read_bytes())
    for name in GROUND_PHYSICS:
        h.update(name.encode())
        h.update(_module_file(name).read_bytes())
    return h.hexdigest()[:12]


@lru_cache(maxsize=None)
def kernels_for(effects: Effects):
    """The kernels module specialised on `effects` (written once, compiled once, cached on disk)."""
    switches = switches_of(effects)
    source = specialised_source(TEMPLATE.read_text(), switches, str(TEMPLATE))
    tag = "".join(str(int(v)) for v in switches.values())
    name = f"granval_kernels_{tag}_{kernels_key(switches)}"
    folder = cache_folder()
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{name}.py"
    written = not path.exists() or path.read_text() != source
    if written:
        with written_whole(path, per_process=True) as partial:   # parallel runs never import half a file
            partial.write_text(source)
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    # a copy written now was never compiled on this machine: its first state compiles on two cores (`startup`)
    module.NEW_HERE = written
    return module
