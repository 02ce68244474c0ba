"""Compile-time specialisation: one copy of kernels.py per set of Effects, with the switches written in.

Numba treats module globals as constants, so each copy compiles to code without the disabled physics. The copies
live in a cache folder (GRANVAL_KERNEL_CACHE, default ~/.cache/granval/kernels) and their names hash the switches
and every solver source file, so editing the solver can never load stale machine code.
"""
from __future__ import annotations

import hashlib
import importlib.util
import os
import re
import sys
from functools import lru_cache
from pathlib import Path

from .effects import Effects

HERE = Path(__file__).parent
TEMPLATE = HERE / "kernels.py"
SWITCHES = re.compile(r"# --- switches.*?# --- end of switches ---", re.S)


def cache_folder() -> Path:
    default = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "granval" / "kernels"
    return Path(os.environ.get("GRANVAL_KERNEL_CACHE", default))


def switches_of(effects: Effects, parallel: bool) -> dict:
    return dict(PARALLEL=parallel, TANGENTIAL=effects.tangential, VARIANT=effects.variant, INTEGRATOR=effects.integrator,
                ROTATION=effects.rotation, WALLS=effects.walls, PERIODIC=effects.periodic, DRAG=effects.drag,
                GRAVITY=effects.gravity)


def _solver_digest() -> str:
    h = hashlib.sha256()
    for path in sorted(HERE.glob("*.py")):
        h.update(path.name.encode())
        h.update(path.read_bytes())
    return h.hexdigest()[:12]


# Below this many particles a thread pool's start-up per step costs more than it saves.
PARALLEL_FROM = 1000


@lru_cache(maxsize=None)
def kernels_for(effects: Effects, parallel: bool = True):
    """The kernels module specialised on `effects` (written once, compiled once, cached on disk)."""
    switches = switches_of(effects, parallel)
    block = "# --- switches (written by specialise.py) ---\n" + "".join(
        f"{k} = {v!r}\n" for k, v in switches.items()) + "# --- end of switches ---"
    source = SWITCHES.sub(lambda _: block, TEMPLATE.read_text(), count=1)
    tag = "".join(str(int(v)) for v in switches.values())
    name = f"granval_kernels_{tag}_{_solver_digest()}"
    folder = cache_folder()
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{name}.py"
    if not path.exists() or path.read_text() != source:
        partial = path.with_suffix(f".{os.getpid()}.tmp")
        partial.write_text(source)
        os.replace(partial, path)  # atomic, so parallel runs never import half a file
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module
