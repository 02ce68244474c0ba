"""Checkpoints and the frame log: what lets a killed run resume to the very trajectory an uninterrupted one writes.

Files next to the output RUN.h5 while a run is under way:
  RUN.h5.frames       the frame log: fixed-size raw records, appended one per stored frame. Append-only flat bytes
                      survive SIGKILL intact up to the last write (HDF5 does not: a writer killed mid-flush can
                      leave an unreadable file), and truncating to k records gives exactly the first k frames.
  RUN.h5.checkpoint   the full solver State (positions, velocities, spins, images, forces and torques of the last
                      step, the neighbour list with its springs, the list's build positions, the wall springs, the
                      energy budget: dissipated energy, last dissipation rate and elastic energy; the beads a
                      [sink] removed, which the resumed run's Model takes as fixed again) plus
                      the number of frames in the log, the scene's SHA-256 and the solver's source digest. Written
                      to a temporary name, fsync'ed and renamed, so it is always a whole checkpoint or the old one.
Neither is trusted when read back: the checkpoint stores the SHA-256 of its arrays and meta, and the CRC-32 of
the frame log's first `frames` records; a damaged checkpoint (cut short, a bit flipped) is moved aside to
RUN.h5.checkpoint.corrupt with a warning and the run starts over, a frame log that fails its CRC starts over too.
The frame log is fsync'ed before the checkpoint that counts its frames is renamed into place, so a checkpoint
never counts frames the disk does not hold. Only at the end is the log converted into RUN.h5 (via RUN.h5.partial
and an atomic rename); a reader therefore sees a complete trajectory or none.
"""
from __future__ import annotations

import json
import os
import zlib
from pathlib import Path

import numpy as np

from granval import __version__
from granval.integrity import DamagedFile, digest, written_whole
from granval.scene import scene_hash  # noqa: F401  (what a checkpoint belongs to; the engine asks here)
from granval.trajectory import OBSERVABLES

# 2: the half neighbour list (start, index, shear, tstart, tentry); 3: SHA-256 and the log's CRC-32; 4: the energy
# budget (State.budget) and the energy observables in the frame log; 5: the full neighbour list (start, index, shear);
# 6: the beads a [sink] removed (State.removed)
FORMAT = 6
STATE_ARRAYS = ("x", "v", "w", "image", "force", "torque", "x_built", "wall_shear", "budget", "removed")
NBR_ARRAYS = ("nbr_start", "nbr_index", "nbr_shear")


def checkpoint_path(out: Path) -> Path:
    return out.with_name(out.name + ".checkpoint")


def frames_path(out: Path) -> Path:
    return out.with_name(out.name + ".frames")


def failed_path(out: Path) -> Path:
    """RUN.h5 -> RUN.failed.h5: where a run stopped by a SimulationError keeps its frames."""
    return out.with_name(out.stem + ".failed" + out.suffix)


def solver_digest() -> str:
    """granval's version and a digest of the solver sources: a checkpoint resumes only under the same code."""
    from .specialise import _solver_digest
    return f"{__version__}+{_solver_digest()}"


def _fsync_folder(folder: Path):
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def save_checkpoint(path: Path, meta: dict, state):
    """Write the State and `meta` atomically (temporary file, fsync, rename)."""
    arrays = {name: getattr(state, name) for name in STATE_ARRAYS}
    for name, array in zip(NBR_ARRAYS, state.nbr):
        arrays[name] = array
    meta = dict(meta, format=FORMAT, step=int(state.step), rebuilds=int(state.rebuilds))
    text = json.dumps(meta, sort_keys=True)
    # (a full disk: the previous checkpoint stays as it was)
    with written_whole(path, per_process=True) as partial, open(partial, "wb") as f:
        np.savez(f, meta=np.array(text), sha256=np.array(_checksum(text, arrays)), **arrays)
        f.flush()
        os.fsync(f.fileno())
    _fsync_folder(path.parent)


def _checksum(meta_text: str, arrays: dict) -> str:
    return digest(np.frombuffer(meta_text.encode(), np.uint8), *(arrays[name] for name in sorted(arrays)))


def load_checkpoint(path: Path):
    """(meta, arrays) of a checkpoint, None when there is none; DamagedFile when it cannot be trusted
    (not a readable archive, arrays missing, or the SHA-256 of meta and arrays not the one stored)."""
    if not path.exists():
        return None
    try:
        with np.load(path, allow_pickle=False) as data:
            text, stored = str(data["meta"]), str(data["sha256"])
            arrays = {name: data[name] for name in data.files if name not in ("meta", "sha256")}
        meta = json.loads(text)
    except Exception as err:  # zipfile.BadZipFile, zlib.error, EOFError, KeyError, ValueError, OSError, ...
        raise DamagedFile(f"unreadable: {type(err).__name__}: {err}") from None
    if _checksum(text, arrays) != stored:
        raise DamagedFile("its SHA-256 does not match its contents")
    missing = [name for name in STATE_ARRAYS + NBR_ARRAYS if name not in arrays]
    if missing or not isinstance(meta, dict):
        raise DamagedFile(f"arrays missing: {', '.join(missing)}")
    return meta, arrays


def restore_state(state, arrays: dict, meta: dict):
    """Overwrite a freshly built State with a checkpoint's arrays; ValueError naming the first array whose shape or
    dtype is not the fresh State's (a checkpoint of another scene or layout, or a damaged one)."""
    for name in STATE_ARRAYS:
        fresh, stored = np.asarray(getattr(state, name)), np.asarray(arrays[name])
        if fresh.shape != stored.shape or fresh.dtype != stored.dtype:
            raise ValueError(f"its array {name} is {stored.dtype}{stored.shape}, the run's is {fresh.dtype}"
                             f"{fresh.shape}")
    for name, fresh in zip(NBR_ARRAYS, state.nbr):
        stored = np.asarray(arrays[name])
        if stored.ndim != np.ndim(fresh) or stored.dtype != np.asarray(fresh).dtype or \
                (name == "nbr_start" and stored.shape != np.shape(fresh)):
            raise ValueError(f"its array {name} is {stored.dtype}{stored.shape}, the run's is "
                             f"{np.asarray(fresh).dtype} of {np.ndim(fresh)} dimensions")
    for name in STATE_ARRAYS:
        setattr(state, name, np.ascontiguousarray(arrays[name]))
    state.nbr = tuple(np.ascontiguousarray(arrays[name]) for name in NBR_ARRAYS)
    state.step = int(meta["step"])
    state.rebuilds = int(meta["rebuilds"])


class FrameLog:
    """Append-only raw frames: step, time, energy observables, position, image, velocity, angular velocity."""

    def __init__(self, path: Path, n: int, keep_frames: int | None = None, crc: int | None = None):
        """Open for appending; `keep_frames` (resume) truncates to that many frames, whose CRC-32 must be `crc`
        (ValueError otherwise), None starts empty. `self.crc` runs over every record appended."""
        self.path = path
        self.dtype = np.dtype([("step", "<i8"), ("time", "<f8")] + [(name, "<f8") for name in OBSERVABLES]
                              + [("position", "<f8", (n, 3)), ("image", "<i4", (n, 3)),
                                 ("velocity", "<f8", (n, 3)), ("angular_velocity", "<f8", (n, 3))])
        if keep_frames is None:
            self.file = open(path, "wb")
            self.frames = 0
            self.crc = 0
        else:
            size = path.stat().st_size
            if size < keep_frames * self.dtype.itemsize:
                raise ValueError(f"{path} holds {size // self.dtype.itemsize} frames, the checkpoint counts "
                                 f"{keep_frames}")
            self.file = open(path, "r+b")
            self.crc = 0
            for _ in range(keep_frames):
                self.crc = zlib.crc32(self.file.read(self.dtype.itemsize), self.crc)
            if crc is not None and self.crc != crc:
                self.file.close()
                raise ValueError(f"{path}: its first {keep_frames} frames do not have the CRC-32 the checkpoint "
                                 "stored (the log is damaged)")
            self.file.truncate(keep_frames * self.dtype.itemsize)
            self.file.seek(0, os.SEEK_END)
            self.frames = keep_frames

    def append(self, step: int, time: float, kinetic_energy: float, position, image, velocity, angular_velocity,
               energies: dict | None = None):
        """One frame; `energies` holds the other OBSERVABLES (NaN where not given)."""
        record = np.zeros(1, self.dtype)
        record["step"], record["time"], record["kinetic_energy"] = step, time, kinetic_energy
        for name in OBSERVABLES[1:]:
            record[name] = (energies or {}).get(name, np.nan)
        record["position"][0], record["image"][0] = position, image
        record["velocity"][0], record["angular_velocity"][0] = velocity, angular_velocity
        data = record.tobytes()
        self.file.write(data)
        self.crc = zlib.crc32(data, self.crc)
        self.frames += 1

    def sync(self):
        self.file.flush()
        os.fsync(self.file.fileno())

    def close(self):
        if not self.file.closed:
            self.file.close()

    def blocks(self, size: int = 256, max_bytes: float = 32e6):
        """Yield the logged frames in blocks (structured arrays) without loading the whole log: at most `size`
        frames and `max_bytes` per block (a 1.5 M-particle frame is 130 MB; 256 of them would not fit)."""
        size = max(1, min(size, int(max_bytes // self.dtype.itemsize)))
        self.file.flush()
        data = np.memmap(self.path, dtype=self.dtype, mode="r", shape=(self.frames,)) if self.frames else []
        for k in range(0, self.frames, size):
            yield np.array(data[k:k + size])
        del data
