"""What a settled bed depends on, and nothing else (Section 2.4's bed, keyed): the scene as it settles, its rest
test and the code that settles it. A bed saved under one key is reused by every run whose scene has that key."""
from __future__ import annotations

import dataclasses
import hashlib
import inspect

import numpy as np

from granval.overrides import settling_scene
from granval.physics import rest_frames
from granval.protocol.settling import settle
from granval.scene import Scene


def state_key(scene: Scene) -> str:
    """Hash of what the settled bed depends on, and nothing else: the scene as it settles (`settling_scene`: the
    particles generated, walls, box, material and contact as [settle] makes them, the time step's inputs) and its
    rest test ([settle] rest_speed), and the code that settles it (`settling_code`). Not the file's text: a
    comment, the [statistics] window, the run's duration or drag zone do not change the bed (nor does the
    [hopper] table, whose plates are among the walls). A bed cut from another scene's: `cut_key`."""
    if scene.settle is not None and scene.settle.cut_from is not None:
        return cut_key(scene)
    h = hashlib.sha256(settling_code().encode())
    stage = settling_scene(scene) if scene.settle is not None else scene
    _feed(h, dataclasses.replace(stage, statistics=None, hopper=None, preset="", text="", source=""))
    _feed(h, scene.settle)
    return h.hexdigest()[:16]


def cut_key(scene: Scene) -> str:
    """The key of a bed cut from another scene's (`protocol.cut`): the parent bed's key, the cut height and the
    cut's code, and what the cut then settles in: the scene as it settles (walls, box, material, contact, dt's
    inputs, its rest test) with its own fixed beads but not the free beads its [sample] generates (the cut's
    replace them), and the code that settles it."""
    from granval.protocol import cut
    h = hashlib.sha256(settling_code().encode())
    h.update(inspect.getsource(cut).encode())
    h.update(state_key(cut.parent_of(scene)).encode())
    stage = settling_scene(scene)
    skipped = ("statistics", "hopper", "preset", "text", "source", "particles")
    for f in dataclasses.fields(stage):
        if f.compare and f.name not in skipped:
            h.update(f.name.encode())
            _feed(h, getattr(stage, f.name))
    p = stage.particles
    for a in (p.position, p.radius):
        _feed(h, a[p.fixed])
    for f in dataclasses.fields(scene.settle):
        if f.name not in ("cut_from", "cut_preset"):    # the parent is its bed's key
            h.update(f.name.encode())
            _feed(h, getattr(scene.settle, f.name))
    return h.hexdigest()[:16]


def settling_code() -> str:
    """What a bed's numbers depend on in code: the kernels and the modules they import, the solver modules and the
    ground floor's physics (`GROUND_PHYSICS`: dt, masses, dampings, effects) the engine imports (not the checkpoint
    module: settling writes no checkpoint; what else the engine imports from granval reads and writes files, and
    the scene is hashed as data) and the settling functions (`settling.settle`, `settling_scene`, `rest_frames`)."""
    from granval.solver.specialise import GROUND_PHYSICS, source_digest
    h = hashlib.sha256(source_digest("kernels").encode())
    h.update(source_digest("engine", within=("granval.solver", *GROUND_PHYSICS), skip=("checkpoint",)).encode())
    for function in (settling_scene, rest_frames, settle):
        h.update(inspect.getsource(function).encode())
    return h.hexdigest()[:16]


def _feed(h, value):
    """Every compared field of a (nested) dataclass into the hash h: names, numbers' reprs, arrays' bytes."""
    if dataclasses.is_dataclass(value):
        for f in dataclasses.fields(value):
            if f.compare:
                h.update(f.name.encode())
                _feed(h, getattr(value, f.name))
    elif isinstance(value, tuple):
        h.update(f"({len(value)}".encode())
        for item in value:
            _feed(h, item)
    elif isinstance(value, np.ndarray):
        a = np.ascontiguousarray(value)
        h.update(f"{a.dtype}{a.shape}".encode())
        h.update(a.tobytes())
    else:
        h.update(f"{type(value).__name__}:{value!r};".encode())
