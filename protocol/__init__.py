"""The paper's protocol (Section 2.4): settle with the slit closed, detect rest, save the bed, open the slit.

The settled bed is computed once, by the Numba engine, and saved as a state file keyed by what it depends on
(`state_key`: the scene as it settles and the code that settles it); every run that starts from it (Numba or
LIGGGHTS) loads the same particles, so both engines start from identical states.
"""
from __future__ import annotations

import dataclasses
import hashlib
import inspect
import io
from pathlib import Path

import h5py
import numpy as np

from granval.integrity import DamagedFile, digest, set_aside, written_whole
from granval.physics import rest_frames
from granval.overrides import settling_scene, with_bed
from granval.scene import Scene, SceneError
from granval.trajectory import hdf5_reason


def state_key(scene: Scene) -> str:
    """Hash of what the settled bed depends on, and nothing else: the scene as it settles (`settling_scene`: the
    particles generated, walls, box, material and contact as [settle] makes them, the time step's inputs) and its
    rest test ([settle] rest_speed), and the code that settles it (`settling_code`). Not the file's text: a
    comment, the [statistics] window, the run's duration or drag zone do not change the bed (nor does the
    [hopper] table, whose plates are among the walls)."""
    h = hashlib.sha256(settling_code().encode())
    stage = settling_scene(scene) if scene.settle is not None else scene
    _feed(h, dataclasses.replace(stage, statistics=None, hopper=None, preset="", text="", source=""))
    _feed(h, scene.settle)
    return h.hexdigest()[:16]


def settling_code() -> str:
    """What a bed's numbers depend on in code: the kernels and the modules they import, the solver modules and the
    ground floor's physics (`GROUND_PHYSICS`: dt, masses, dampings, effects) the engine imports (not the checkpoint
    module: settling writes no checkpoint; what else the engine imports from granval reads and writes files, and
    the scene is hashed as data) and the settling functions here."""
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


class MovingBed(SceneError):
    """The settled bed is not at rest by the [settle] cap (and moving beds were not allowed)."""


def settle(scene: Scene, *, progress: bool = False) -> dict:
    """Run the settling stage with the Numba engine until the bed is at rest, at most [settle] duration (the cap).

    At rest: the fastest free particle slower than rest_speed in `rest_frames` consecutive frames.
    """
    from granval.solver.engine import advance, build_model, check_finite, initial_state
    model = build_model(settling_scene(scene))
    state = initial_state(model)
    ts = model.timestep
    free = ~model.fixed
    needed, quiet = rest_frames(scene), 0
    max_speed = float("inf")
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=ts.frames, unit="frame", desc="settling", leave=False, disable=None)
    for _ in range(ts.frames):
        advance(model, state, ts.steps_per_frame)
        check_finite(model, state)
        if bar is not None:
            bar.update(1)
        max_speed = float(np.sqrt((state.v[free] ** 2).sum(axis=1)).max())
        quiet = quiet + 1 if max_speed < scene.settle.rest_speed else 0
        if quiet >= needed:
            break
    if bar is not None:
        bar.close()
    w = state.w if model.effects.rotation else np.zeros_like(state.v)
    return dict(position=state.x.copy(), velocity=state.v.copy(), angular_velocity=w.copy(),
                radius=model.radius.copy(), fixed=model.fixed.copy(), time=state.step * ts.dt,
                max_speed=max_speed, rested=bool(quiet >= needed))


def check_at_rest(scene: Scene, state: dict, *, allow_moving: bool = False, where: str = ""):
    """Refuse a bed that did not come to rest (MovingBed, one line naming its fastest speed and the cap)."""
    if state["rested"] or allow_moving:
        return
    name = where or (scene.source or "the scene")
    preset = f" (preset {scene.preset})" if scene.preset else ""
    raise MovingBed(f"{name}{preset}: the bed is not at rest after {float(state['time']):.3g} s of settling "
                    f"(the cap, [settle] duration = {scene.settle.duration:g} s): its fastest particle moves at "
                    f"{float(state['max_speed']):.3g} m/s, at rest means below [settle] rest_speed = "
                    f"{scene.settle.rest_speed:g} m/s for {rest_frames(scene)} frames; raise settle.duration, or "
                    "run with --allow-moving-bed to accept it")


def bed_attrs(info: dict) -> dict:
    """What a run records of the bed it started from (H5MD run attributes): the settled bed's facts."""
    keys = ("settled_time", "settled_max_speed", "settled_at_rest", "allow_moving_bed")
    return {key: info[key] for key in keys if key in info}


STATE_ARRAYS = ("position", "velocity", "angular_velocity", "radius", "fixed")
STATE_ATTRS = ("time", "max_speed", "rested")


def _bed_digest(state: dict) -> str:
    return digest(*(np.asarray(state[key]) for key in STATE_ARRAYS),
                  np.array([float(state["time"]), float(state["max_speed"]), float(bool(state["rested"]))]))


def save_state(path: Path, state: dict, attrs: dict):
    """The bed to `path` (via .partial and a rename), with the SHA-256 of its arrays and facts. The HDF5 file is
    built in memory and written with plain file I/O, so a full disk is a clean OSError (HDF5 failing a write
    mid-file leaves its library in a state that crashes the interpreter at exit)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    image = io.BytesIO()
    with h5py.File(image, "w") as f:
        for key in STATE_ARRAYS:
            f.create_dataset(key, data=state[key])
        for key in STATE_ATTRS:
            f.attrs[key] = state[key]
        for key, value in attrs.items():
            f.attrs[key] = value
        f.attrs["sha256"] = _bed_digest(state)
    try:
        with written_whole(path) as partial:
            partial.write_bytes(image.getbuffer())
    except OSError as err:
        raise OSError(err.errno, err.strerror, str(path)) from None


def load_state(path: Path) -> dict:
    """A saved bed, checked: readable HDF5 with every array (`_open_state`), shapes that fit together, finite
    values, its SHA-256 (beds written before the checksum: the structure alone). DamagedFile says what is wrong."""
    try:
        with _open_state(path) as f:
            state = {key: f[key][()] for key in STATE_ARRAYS}
            state.update({key: f.attrs[key] for key in STATE_ATTRS})
            stored = f.attrs.get("sha256")
            attrs = {key: f.attrs[key] for key in ("scene", "preset", "key") if key in f.attrs}
    except SceneError as err:
        raise DamagedFile(str(err)) from None
    except Exception as err:   # OSError (a truncated dataset), ...
        raise DamagedFile(f"{path}: not a readable settled bed ({type(err).__name__}: {err})") from None
    n = len(np.atleast_1d(state["radius"]))
    shapes = {key: np.shape(state[key]) for key in STATE_ARRAYS}
    if any(shapes[key] != (n, 3) for key in STATE_ARRAYS[:3]) or shapes["fixed"] != (n,) or shapes["radius"] != (n,):
        raise DamagedFile(f"{path}: the bed's arrays do not fit together ({shapes})")
    if not all(np.isfinite(np.asarray(state[key], float)).all() for key in STATE_ARRAYS[:4]):
        raise DamagedFile(f"{path}: the bed holds non-finite values")
    state["fixed"] = state["fixed"].astype(bool)
    if stored is not None and (stored.decode() if isinstance(stored, bytes) else str(stored)) != _bed_digest(state):
        raise DamagedFile(f"{path}: its SHA-256 does not match its contents")
    state["attrs"] = {k: (v.decode() if isinstance(v, bytes) else str(v)) for k, v in attrs.items()}
    return state


def check_bed(scene: Scene, path: Path) -> dict:
    """load_state, and the bed must be this scene's: its particle count, radii and fixed flags (DamagedFile)."""
    state = load_state(path)
    p = scene.particles
    if len(state["radius"]) != p.count or not (np.array_equal(state["radius"], p.radius)
                                                and np.array_equal(state["fixed"], p.fixed)):
        raise DamagedFile(f"{path}: a bed of {len(state['radius'])} particles that are not this scene's "
                          f"{p.count} (it belongs to another scene)")
    attrs = state["attrs"]
    if "key" in attrs:     # the hash of what the bed depends on (state_key); older beds: their scene text
        other = attrs["key"] != state_key(scene)
    else:
        other = attrs.get("scene", scene.text) != scene.text or attrs.get("preset", scene.preset) != scene.preset
    if other:
        raise DamagedFile(f"{path}: this settled bed belongs to another scene, preset or solver version")
    return state


def _open_state(path: Path) -> h5py.File:
    """A settled bed opened for reading; a missing, foreign or unreadable file refused in one line naming it."""
    path = Path(path)
    if not path.is_file():
        raise SceneError(f"{path}: no such settled bed (make one with granval settle, or run with --states)")
    try:
        f = h5py.File(path, "r")
    except OSError as err:
        raise SceneError(f"{path}: not a settled bed: not an HDF5 file granval can open ({hdf5_reason(err)})") \
            from None
    missing = [k for k in STATE_ARRAYS if k not in f] + [k for k in STATE_ATTRS if k not in f.attrs]
    if missing:
        f.close()
        raise SceneError(f"{path}: not a settled bed of granval settle: it has no {missing[0]}")
    return f


def settled_state_path(scene: Scene, folder: Path) -> Path:
    name = Path(scene.source).stem if scene.source else "scene"
    return Path(folder) / f"{name}-{scene.preset or 'base'}-{state_key(scene)}.settled.h5"


def _opened(scene: Scene, path: Path, allow_moving: bool) -> tuple[Scene, dict]:
    """The scene with its particles replaced by the bed saved at `path`, slit open (no [settle] stage left);
    refused (MovingBed) if that bed is not at rest, unless `allow_moving`."""
    state = load_state(path)
    check_at_rest(scene, state, allow_moving=allow_moving, where=str(path))
    opened = with_bed(scene, state)
    return opened, dict(settled_state=str(path), settled_time=float(state["time"]),
                        settled_max_speed=float(state["max_speed"]), settled_at_rest=bool(state["rested"]),
                        allow_moving_bed=bool(allow_moving))


def prepare(scene: Scene, state_folder: Path, *, progress: bool = False, log=print,
            allow_moving: bool = False) -> tuple[Scene, dict]:
    """The scene a run starts from: opened after settling (reusing a saved bed) if it has a [settle] stage.

    A bed not at rest by the cap is kept in the folder (a second try with `allow_moving` reuses it) and refused.
    """
    if scene.settle is None:
        return scene, {}
    path = settled_state_path(scene, state_folder)
    if path.exists():
        try:
            check_bed(scene, path)
            log(f"settled bed: reusing {path}")
        except DamagedFile as err:
            set_aside(path, str(err).removeprefix(f"{path}: "), "settling the bed again")
    if not path.exists():
        log(f"settling the bed (until at rest, at most {scene.settle.duration:g} s) ...")
        state = settle(scene, progress=progress)
        save_state(path, state, dict(scene=scene.text, preset=scene.preset, key=state_key(scene)))
        log(f"settled bed: {'at rest' if state['rested'] else 'NOT at rest'} after {state['time']:.3f} s "
            f"(fastest particle {state['max_speed']:.2e} m/s), saved to {path}")
    return _opened(scene, path, allow_moving)


def settle_to(scene: Scene, path: Path, *, progress: bool = False, allow_moving: bool = False) -> dict:
    """Settle the bed and save it under an explicit name (the make pipeline's target), keyed like `prepare`'s.

    A bed not at rest by the cap is refused (MovingBed) and not written, unless `allow_moving`.
    """
    state = settle(scene, progress=progress)
    check_at_rest(scene, state, allow_moving=allow_moving, where=str(scene.source or path))
    save_state(Path(path), state, dict(scene=scene.text, preset=scene.preset, key=state_key(scene)))
    return state


def open_settled(scene: Scene, path: Path, *, allow_moving: bool = False) -> tuple[Scene, dict]:
    """The scene opened from a bed saved by `settle_to`; refused if the bed was settled from another scene, or is
    not at rest (unless `allow_moving`)."""
    try:
        key = load_state(path)["attrs"].get("key", "")
    except DamagedFile as err:
        raise SceneError(f"--settled {err}; settle it again: granval settle") from None
    # beds saved by `prepare` before they carried their key have it in their name (settled_state_path)
    key = key or path.name.removesuffix(".settled.h5").rsplit("-", 1)[-1]
    if key != state_key(scene):
        raise SceneError(f"{path}: this settled bed belongs to another scene, preset or solver version "
                         "(settle it again: granval settle)")
    try:
        check_bed(scene, path)
    except DamagedFile as err:
        raise SceneError(f"--settled {err}; settle it again: granval settle") from None
    return _opened(scene, path, allow_moving)
