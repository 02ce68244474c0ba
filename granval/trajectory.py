"""Trajectories in HDF5 laid out per H5MD 1.1, written by both engines and read by everything downstream.

Layout (F frames, N particles; every dataset with a physical dimension carries H5MD's `unit` attribute, SI):
  /h5md                                   version [1, 1], author, creator (granval + version), modules/units (SI)
  /particles/all/box                      dimension = 3, boundary = periodic|none per axis, offset (3,) m
  /particles/all/box/edges/{step,time,value}         value (F, 3) m: the box is constant, stored per frame as
                                                     H5MD's time-dependent element (what MDAnalysis reads)
  /particles/all/position/{step,time,value}          value (F, N, 3) m, wrapped into periodic boxes; time in s
  /particles/all/image/{step,time,value}             value (F, N, 3) int32: periodic image counts
  /particles/all/velocity/{step,time,value}          (F, N, 3) m s-1
  /particles/all/angular_velocity/{step,time,value}  (F, N, 3) s-1
  /particles/all/{radius, mass, fixed, id}           time-independent, (N,): m, kg, flag, index
  /observables/kinetic_energy/{step,time,value}      (F,) translational + rotational, J
  /observables/rotational_energy/{...}               (F,) its rotational part, J
  /observables/gravitational_energy/{...}            (F,) -sum m g.x over free particles, x unwrapped, J
  /observables/elastic_energy/{...}                  (F,) normal and tangential springs, pairs and walls, J
  /observables/dissipated_energy/{...}               (F,) cumulative: dashpots, Coulomb sliding, drag, J
                                          (LIGGGHTS gives no contact energies: NaN in its elastic and dissipated)
  /parameters/granval                     attributes: scene (TOML text), engine, engine_version, dt, ...
Files written before the units (edges a fixed (3,) dataset, the lower corner named `origin`) are read as well.

The file is written to `<out>.partial` and renamed on `close()`, so a crash never leaves a truncated file under the
final name and never overwrites a good earlier run. `close()` also writes RUN.xdmf beside it (granval/xdmf.py: the
frames as a point cloud for ParaView and VisIt, over per-frame views in /xdmf) the same way.
"""
from __future__ import annotations

import os
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np

from granval import __version__, claim
from granval.integrity import partial_name
from granval.limits import check_memory
from granval.provenance import code_revision
from granval.xdmf import write_views

TIME_SERIES = ("position", "image", "velocity", "angular_velocity")
REQUIRED = ("particles/all/box", "particles/all/radius", "particles/all/mass", "particles/all/fixed",
            *(f"particles/all/{name}/value" for name in TIME_SERIES), "observables/kinetic_energy/value",
            "parameters/granval")
# the energy budget (docs/verification-benchmarks.md): kinetic + gravitational + elastic + dissipated is constant
ENERGY_BUDGET = ("kinetic_energy", "gravitational_energy", "elastic_energy", "dissipated_energy")
OBSERVABLES = ("kinetic_energy", "rotational_energy", "gravitational_energy", "elastic_energy", "dissipated_energy")
# H5MD's units module spelling (https://nongnu.org/h5md/modules/units.html)
UNITS = dict(position="m", velocity="m s-1", angular_velocity="s-1", edges="m", radius="m", mass="kg", offset="m",
             time="s", **{name: "J" for name in OBSERVABLES})


def xdmf_path(run: str | Path) -> Path:
    """RUN.xdmf beside RUN.h5: the run for ParaView and VisIt (granval/xdmf.py)."""
    return Path(run).with_suffix(".xdmf")


class TrajectoryWriter:
    """Stream frames into an H5MD file; the file appears under its final name only on `close()`."""

    def __init__(self, out: str | Path, *, radius, mass, fixed, box_lo, box_hi, periodic, attrs: dict,
                 observables=("kinetic_energy",)):
        """`observables`: the per-frame scalars under /observables, each given to every `append`."""
        self.out = Path(out)
        self.partial = partial_name(self.out)
        self.out.parent.mkdir(parents=True, exist_ok=True)
        claim.acquire(self.out)        # one writer of `out` (and of its partial): ClaimError for a second
        self._claimed = True
        try:
            self.file = h5py.File(self.partial, "w")
        except BaseException:
            self._release()
            raise
        n = len(radius)
        self.n = n
        f = self.file
        h5md = f.create_group("h5md")
        h5md.attrs["version"] = np.array([1, 1])
        h5md.create_group("author").attrs["name"] = "granval"
        creator = h5md.create_group("creator")
        creator.attrs["name"] = "granval"
        creator.attrs["version"] = __version__
        units = h5md.create_group("modules/units")
        units.attrs["version"] = np.array([1, 0])
        units.attrs["system"] = "SI"
        group = f.create_group("particles/all")
        box = group.create_group("box")
        box.attrs["dimension"] = 3
        box.attrs["boundary"] = np.array([b"periodic" if p else b"none" for p in periodic])
        self.edges = np.asarray(box_hi, float) - np.asarray(box_lo, float)
        self._unit(box.create_dataset("offset", data=np.asarray(box_lo, float)), "offset")
        for name, data, dtype in (("radius", radius, float), ("mass", mass, float), ("fixed", fixed, np.int8),
                                  ("id", np.arange(n), np.int64)):
            self._unit(group.create_dataset(name, data=np.asarray(data, dtype)), name)
        self.series = {}
        for name in TIME_SERIES:
            dtype = np.int32 if name == "image" else np.float64
            self.series[name] = self._element(group, name, (n, 3), dtype)
        self.series["edges"] = self._element(box, "edges", (3,), np.float64)
        self.observables = tuple(observables)
        for name in self.observables:
            self.series[name] = self._element(f.require_group("observables"), name, (), np.float64)
        params = f.create_group("parameters/granval")
        params.attrs["code_commit"] = code_revision()     # the code that wrote it (granval.provenance)
        for key, value in attrs.items():
            params.attrs[key] = value
        self.frames = 0
        self.pending = []

    @staticmethod
    def _unit(dataset, name):
        if name in UNITS:
            dataset.attrs["unit"] = UNITS[name]
        return dataset

    @classmethod
    def _element(cls, parent, name, shape, dtype):
        """An H5MD time-dependent element: step, time (s) and value (F, *shape) datasets, extensible in F."""
        g = parent.create_group(name)
        chunk_frames = max(1, min(64, int(4e6 // max(1, 8 * int(np.prod(shape, dtype=np.int64))))))
        # fletcher32: HDF5 checksums every chunk, so a reader meets a damaged chunk as an error, not as data
        return (g.create_dataset("step", shape=(0,), maxshape=(None,), dtype=np.int64, chunks=(1024,),
                                 fletcher32=True),
                cls._unit(g.create_dataset("time", shape=(0,), maxshape=(None,), dtype=np.float64, chunks=(1024,),
                                           fletcher32=True), "time"),
                cls._unit(g.create_dataset("value", shape=(0,) + shape, maxshape=(None,) + shape, dtype=dtype,
                                           chunks=(chunk_frames,) + shape, fletcher32=True), name))

    def append(self, step: int, time: float, *, position, image, velocity, angular_velocity, **observables):
        """Queue one frame; frames are written in blocks (resizing HDF5 datasets per frame is slow)."""
        if set(observables) != set(self.observables):
            raise ValueError(f"frame observables {sorted(observables)} are not the file's {sorted(self.observables)}")
        frame = dict(position=np.array(position, float), image=np.array(image, np.int32),
                     velocity=np.array(velocity, float), angular_velocity=np.array(angular_velocity, float),
                     edges=self.edges)
        frame.update({name: float(value) for name, value in observables.items()})
        self.pending.append((step, time, frame))
        if len(self.pending) * self.n * 100 > 32e6 or len(self.pending) >= 256:
            self.flush()

    def flush(self):
        if not self.pending:
            return
        k, m = self.frames, len(self.pending)
        steps = np.array([p[0] for p in self.pending], np.int64)
        times = np.array([p[1] for p in self.pending], float)
        for name, (s, t, v) in self.series.items():
            for ds in (s, t, v):
                ds.resize(k + m, axis=0)
            s[k:] = steps
            t[k:] = times
            v[k:] = np.array([p[2][name] for p in self.pending])
        self.frames += m
        self.pending = []
        self.file.flush()

    def set_attrs(self, **attrs):
        for key, value in attrs.items():
            self.file["parameters/granval"].attrs[key] = value

    def close(self):
        """Finish the file and move it, and the RUN.xdmf that describes it, to their final names (each rename
        atomic on POSIX)."""
        self.flush()
        self.file.attrs["complete"] = True
        xdmf = xdmf_path(self.out)
        xdmf_partial = partial_name(xdmf)
        xdmf_partial.write_text(write_views(self.file, self.out.name))
        self.file.close()
        os.replace(self.partial, self.out)
        os.replace(xdmf_partial, xdmf)
        self._release()

    def _release(self):
        if self._claimed:
            self._claimed = False
            claim.release(self.out)

    def close_incomplete(self, path: str | Path, reason: str):
        """Keep the frames written so far under `path`, marked failed and without `complete` (readers refuse it)."""
        self.flush()
        self.file.attrs["failed"] = reason
        self.file.close()
        os.replace(self.partial, path)
        self._release()

    def abort(self):
        """Drop the partial file; an earlier complete run under the final name is left untouched."""
        try:
            self.file.close()
        finally:
            self.partial.unlink(missing_ok=True)
            self._release()


@dataclass
class Trajectory:
    """A trajectory read back into memory (engine-blind)."""
    step: np.ndarray
    time: np.ndarray
    position: np.ndarray
    image: np.ndarray
    velocity: np.ndarray
    angular_velocity: np.ndarray
    kinetic_energy: np.ndarray
    radius: np.ndarray
    mass: np.ndarray
    fixed: np.ndarray
    box_lo: np.ndarray
    box_hi: np.ndarray
    periodic: tuple[bool, bool, bool]
    attrs: dict = field(default_factory=dict)
    observables: dict = field(default_factory=dict)  # every /observables/NAME/value, kinetic_energy included

    @property
    def unwrapped_position(self) -> np.ndarray:
        """Positions continued across periodic boundaries (image counts times box edges added)."""
        return self.position + self.image * (self.box_hi - self.box_lo)


def read_trajectory(path: str | Path, frames=None) -> Trajectory:
    """The run at `path`; `frames` (indices, negative from the end) reads only those frames. A file that is not a
    complete run raises ValueError (FileNotFoundError if absent) naming the file and what is wrong with it: not HDF5,
    an element missing or damaged (an object header that does not open), shapes that do not fit, a chunk failing
    its Fletcher-32 checksum."""
    path = Path(path)
    with _open_run(path) as f, _damage_named(path):
        g = f["particles/all"]
        count, n = g["position/value"].shape[:2]
        pick = slice(None) if frames is None else _frame_indices(path, frames, count)
        frames = count if frames is None else len(pick)
        check_memory(frames * n * (3 * 3 * 8 + 4 * 3), f"{path}: reading its {frames} frames of {n} particles")
        box = g["box"]
        origin = box["offset" if "offset" in box else "origin"][()]
        # H5MD's time-dependent edges (this writer) or a fixed dataset (files written before the units)
        edges = box["edges/value"][0] if isinstance(box["edges"], h5py.Group) else box["edges"][()]
        boundary = [b.decode() if isinstance(b, bytes) else str(b) for b in box.attrs["boundary"]]
        traj = Trajectory(
            step=g["position/step"][pick], time=g["position/time"][pick], position=g["position/value"][pick],
            image=g["image/value"][pick], velocity=g["velocity/value"][pick],
            angular_velocity=g["angular_velocity/value"][pick],
            kinetic_energy=f["observables/kinetic_energy/value"][pick],
            radius=g["radius"][()], mass=g["mass"][()], fixed=g["fixed"][()].astype(bool),
            box_lo=origin, box_hi=origin + edges, periodic=tuple(b == "periodic" for b in boundary),
            attrs={k: (v.decode() if isinstance(v, bytes) else v)
                   for k, v in f["parameters/granval"].attrs.items()},
            observables={name: f[f"observables/{name}/value"][pick] for name in f["observables"]})
        return _fitting(path, traj)


@contextmanager
def _damage_named(path: Path):
    """Any failure of reading a run's structure as one ValueError naming the file: a missing element (KeyError),
    a damaged object header, attribute or chunk (h5py raises OSError, KeyError, RuntimeError, TypeError ...)."""
    try:
        yield
    except ValueError as err:              # ours (named already: shapes, frames, memory) or h5py's
        if str(path) in str(err):
            raise
        raise ValueError(f"{path}: damaged run file ({_one_line(hdf5_reason(err))})") from None
    except KeyError as err:
        reason = _missing(err)
        kind = "damaged run file" if "header" in reason or "signature" in reason or "checksum" in reason \
            else "not a complete granval run"
        raise ValueError(f"{path}: {kind} ({_one_line(reason)})") from None
    except OSError as err:
        raise ValueError(f"{path}: unreadable run file ({_one_line(hdf5_reason(err))})") from None
    except (RuntimeError, TypeError, IndexError, AttributeError, UnicodeDecodeError, OverflowError,
            MemoryError) as err:
        raise ValueError(f"{path}: damaged run file ({type(err).__name__}: {_one_line(hdf5_reason(err))})") \
            from None


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


def _fitting(path: Path, traj: Trajectory) -> Trajectory:
    """The trajectory if its elements' shapes fit together (F frames of N particles), else ValueError."""
    frames, n = traj.position.shape[:2]
    per_particle = (traj.position, traj.velocity, traj.angular_velocity, traj.image)
    fits = (all(a.shape == (frames, n, 3) for a in per_particle)
            and traj.step.shape == traj.time.shape == traj.kinetic_energy.shape == (frames,)
            and traj.radius.shape == traj.mass.shape == traj.fixed.shape == (n,)
            and all(np.shape(v) == (frames,) for v in traj.observables.values())
            and np.shape(traj.box_lo) == np.shape(traj.box_hi) == (3,) and len(traj.periodic) == 3)
    if not fits:
        raise ValueError(f"{path}: not a complete granval run (its elements' shapes do not fit together)")
    return traj


def trajectory_frames(path: str | Path) -> int:
    """How many frames the run at `path` holds (checked as read_trajectory checks it)."""
    path = Path(path)
    with _open_run(path) as f, _damage_named(path):
        return int(f["particles/all/position/value"].shape[0])


def _open_run(path: Path) -> h5py.File:
    """The run opened for reading; a missing, non-HDF5, unfinished or structurally damaged file refused in one
    line naming it: every required object must open (its header read), besides the chunks' checksums."""
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such trajectory file")
    if path.is_dir():
        raise ValueError(f"{path}: is a folder, not a trajectory file")
    try:
        f = h5py.File(path, "r")
    except OSError as err:
        raise ValueError(f"{path}: not a run: not an HDF5 file granval can open ({hdf5_reason(err)})") from None
    except Exception as err:  # noqa: BLE001 (h5py on a damaged superblock: RuntimeError, ...)
        raise ValueError(f"{path}: not a run: not an HDF5 file granval can open "
                         f"({type(err).__name__}: {_one_line(hdf5_reason(err))})") from None
    try:
        with _damage_named(path):
            missing = [name for name in REQUIRED if name not in f]
            complete = f.attrs.get("complete", False)
            if not missing:
                check_objects(f)
    except BaseException:
        f.close()
        raise
    if missing or not complete:
        f.close()
        if missing:
            raise ValueError(f"{path}: not a granval run: it has no {missing[0]} (an HDF5 file, but not the H5MD "
                             "layout of granval/trajectory.py)")
        raise ValueError(f"{path}: the trajectory is incomplete (the run that wrote it did not finish)")
    return f


def check_objects(f: h5py.File):
    """Open every object of the run, its header and attributes (and a dataset's shape and type): a damaged object
    header raises here (h5py: KeyError, OSError, RuntimeError, ...), not later mid-analysis. Headers only, no data.
    Of /xdmf (ParaView's per-frame views, four virtual datasets a frame, which no reader of granval's opens and
    which cost a millisecond each to open) the groups, not each view."""
    def touch(obj):
        if isinstance(obj, h5py.Dataset):
            obj.shape, obj.dtype, obj.chunks   # noqa: B018
        dict(obj.attrs)

    def visit(group):
        for name in group:
            obj = group[name]
            touch(obj)
            if isinstance(obj, h5py.Group) and obj.name != "/xdmf" and not obj.name.startswith("/xdmf/"):
                visit(obj)
            elif obj.name == "/xdmf":
                for view in obj.values():          # the views' groups, one per element
                    touch(view)
    dict(f.attrs)
    for name in REQUIRED:
        touch(f[name])
    visit(f)


def hdf5_reason(err) -> str:
    """h5py's message without its call-site prefix ("Unable to synchronously open file (file signature ...)")."""
    text = str(err)
    inner = text[text.find("(") + 1:text.rfind(")")] if "(" in text and text.endswith(")") else text
    return inner or text


def _missing(err: KeyError) -> str:
    return hdf5_reason(err.args[0]) if err.args and isinstance(err.args[0], str) else "a dataset"


def _frame_indices(path: Path, frames, count: int) -> list:
    """Frame indices in [-count, count) as the increasing, distinct list h5py selects with."""
    picked = sorted({int(k) % count if -count <= int(k) < count else _no_frame(path, int(k), count)
                     for k in frames})
    if not picked:
        raise ValueError(f"{path}: no frames asked for")
    return picked


def _no_frame(path: Path, k: int, count: int):
    raise ValueError(f"{path}: frame {k} does not exist (the run has {count} frames: 0 to {count - 1}, "
                     f"or -{count} to -1 from the end)")
