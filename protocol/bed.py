"""The settled bed as a file: saved whole with the SHA-256 of its arrays and facts, read back checked (shapes,
finite values, checksum, the scene it belongs to by its key), named by the scene, preset and key."""
from __future__ import annotations

import io
from pathlib import Path

import h5py
import numpy as np

from granval.integrity import DamagedFile, digest, written_whole
from granval.protocol.key import state_key
from granval.scene import Scene, SceneError
from granval.trajectory import hdf5_reason


STATE_ARRAYS = ("position", "velocity", "angular_velocity", "radius", "fixed")
STATE_ATTRS = ("time", "max_speed", "rested")
CUT_ATTRS = ("cut_parent", "cut_parent_key", "cut_below_y", "cut_kept")   # a bed cut from another's (protocol.cut)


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
    try:   # per process: two runs settling one bed at once each rename a whole copy of it (the same bed)
        with written_whole(path, per_process=True) as partial:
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
            attrs = {key: f.attrs[key] for key in ("scene", "preset", "key", *CUT_ATTRS) if key in f.attrs}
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
    """load_state, and the bed must be this scene's: its particle count, radii and fixed flags (a bed cut from
    another scene's: its fixed beads' radii, the free ones being the cut's) (DamagedFile)."""
    state = load_state(path)
    p = scene.particles
    if scene.settle is not None and scene.settle.cut_from is not None:
        mine = np.array_equal(state["radius"][state["fixed"]], p.radius[p.fixed])
    else:
        mine = len(state["radius"]) == p.count and np.array_equal(state["radius"], p.radius) \
            and np.array_equal(state["fixed"], p.fixed)
    if not mine:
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
