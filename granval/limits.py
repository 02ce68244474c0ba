"""How many particles a region can hold and how much memory a run needs, checked before anything is allocated.

A typo'd `count = 2000000000` must be refused in a millisecond with the numbers, not allocated until the kernel
kills the process (and other work on the machine with it). Two bounds:
- capacity: a cubic lattice holds prod(floor(L / spacing)) sites; random sequential addition of spheres jams
  near a volume fraction of 0.38, so no more than 0.40 V / v_smallest fit.
- memory: the run's arrays per particle (below) times the count, against MemAvailable of /proc/meminfo or the
  cgroup's limit, whichever is smaller.
"""
from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from granval.rows import ROW_ROOM

RANDOM_JAMMING = 0.40   # just above the jamming fraction of random sequential addition (0.38 in 3 D)
# Half-list entries per particle: contacts within d (1 + skin) at the densest packing (0.74), half of them.
DENSE_FRACTION = 0.7405


class MemoryLimitError(ValueError):
    """The arrays of a run (or of a trajectory to read) would not fit the memory available."""


def lattice_capacity(lo, hi, spacing: float) -> float:
    """Sites of a cubic lattice of `spacing` inside [lo, hi] (a float: it may exceed any integer type)."""
    with np.errstate(over="ignore"):
        per_axis = np.floor((np.asarray(hi, float) - np.asarray(lo, float)) / spacing + 1e-9)
        return float(np.prod(np.maximum(per_axis, 0.0)))


def random_capacity(lo, hi, smallest_diameter: float) -> float:
    """An upper bound of the spheres random sequential addition can place in [lo, hi]."""
    with np.errstate(over="ignore"):
        volume = float(np.prod(np.maximum(np.asarray(hi, float) - np.asarray(lo, float), 0.0)))
    sphere = math.pi / 6.0 * smallest_diameter ** 3
    return math.inf if sphere == 0.0 else float(np.floor(RANDOM_JAMMING * volume / sphere))


def neighbour_entries(skin: float) -> float:
    """Full-list entries per particle at the densest packing: spheres within a cut-off d (1 + skin)."""
    return DENSE_FRACTION * 8.0 * (1.0 + skin) ** 3


def bytes_per_particle(*, rotation: bool, history: bool, walls: int, skin: float, rk2: bool = False) -> float:
    """Peak bytes per particle of a Numba run: scene, model, State and its per-frame copy, neighbour list (old
    and new at a rebuild, cells), wall candidates and springs, one frame record, and the
    trajectory's bounded blocks (`checkpoint.FrameLog.blocks`, the writer's queue: counted as 2 frames)."""
    vec = 24.0
    per = 81.0 + 33.0                                  # scene particles; model radius, masses, inertia, fixed
    state = 4 * vec + 12 + (2 * vec if rotation else 0) + (walls * vec if history else 0) + 8
    per += 2 * state                                   # State and the frame's good copy (guards)
    per += vec + (vec if rotation else 0)              # scratch velocities
    entry = 8 + (3 * vec if history else 0)           # index, springs (+ copies)
    per += 2 * (neighbour_entries(skin) * entry + 8)   # old and new list at a rebuild (start)
    per += 8 * 3 + 8 * 9                               # rebuild: cell ids, order, counts; cell starts (<= 8 n)
    per += 4 * 8 + 8 * (neighbour_entries(skin) + ROW_ROOM)  # the scan: positions and radii in cell order,
                                                             # rows with ROW_ROOM entries to spare
    per += 8 + 8 * neighbour_entries(skin) * (3 if history else 2)  # the force kernel's view of the list: the
    # rows' tested entries (built at full length, then copied) and, with history, the springs' twins
    per += 8 + 8 * max(1, walls)                       # wall candidates
    frame = 3 * 3 * 8 + 12                             # position, image, velocity, spin of one frame
    per += 3 * frame                                   # the frame being logged, two frames of trajectory blocks
    if rk2:
        per += 3 * vec + (2 * vec if rotation else 0) + neighbour_entries(skin) * 3 * vec * history + \
            (3 * walls * vec if history else 0)
    return per


def available_memory() -> tuple[int, str]:
    """(bytes, where from): MemAvailable of /proc/meminfo, lowered to the cgroup's free limit when there is one."""
    found = []
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                found.append((int(line.split()[1]) * 1024, "MemAvailable in /proc/meminfo"))
    except (OSError, ValueError, IndexError):
        pass
    v1 = "/sys/fs/cgroup/memory/memory."
    for limit, usage in (("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory.current"),
                         (v1 + "limit_in_bytes", v1 + "usage_in_bytes")):
        try:
            cap = Path(limit).read_text().strip()
            if cap != "max" and int(cap) < 1 << 60:
                found.append((max(0, int(cap) - int(Path(usage).read_text())), f"the cgroup limit {limit}"))
        except (OSError, ValueError):
            pass
    if not found:
        return (1 << 62), "unknown (no /proc/meminfo)"
    return min(found)


def human(n: float) -> str:
    for unit in ("B", "kB", "MB", "GB", "TB", "PB"):
        if abs(n) < 1000 or unit == "PB":
            return f"{n:.3g} {unit}" if unit != "B" else f"{n:.0f} B"
        n /= 1000.0
    return f"{n:.3g} PB"


def check_memory(needed: float, what: str):
    """MemoryLimitError naming `what`, the bytes needed and those available, when `needed` does not fit."""
    override = os.environ.get("GRANVAL_MEMORY_AVAILABLE")   # tests: pretend a smaller machine
    available, source = (int(override), "GRANVAL_MEMORY_AVAILABLE") if override else available_memory()
    if needed > available:
        raise MemoryLimitError(f"{what} needs about {human(needed)} of memory, {human(available)} is available "
                               f"({source}); lower the count or use a larger machine")


def run_bytes(scene) -> float:
    """Peak bytes of a Numba run of `scene` (its effects decide which arrays exist)."""
    from granval.effects import effects_of
    fx = effects_of(scene)
    per = bytes_per_particle(rotation=fx.rotation, history=fx.history, walls=len(scene.planes) + len(scene.segments),
                             skin=scene.skin, rk2=scene.time.integrator == "rk2")
    return per * scene.particles.count


def check_run_memory(scene, what: str = "the run"):
    """Refuse a Numba run whose arrays would not fit (after command-line overrides changed the model)."""
    check_memory(run_bytes(scene), f"{what} of {scene.particles.count} particles")


# --- the work and the disk a run needs, checked before it starts ---------------------------------------------------

SMALL_DT_FACTOR = 10.0     # dt more than this far below tau/N (or [time] dt) only because of output_interval: refused
# bytes of the files a run writes (granval/trajectory.py's H5MD, granval/xdmf.py, solver/checkpoint.py's frame log,
# LIGGGHTS' text dump), measured on runs of 1 to 10,000 beads: per stored frame and per bead in a frame
H5MD_FIXED = 300e3        # the layout and the first chunks of its 30 extensible datasets (1024 steps and times each)
H5MD_FRAME, H5MD_BEAD_FRAME, H5MD_BEAD = 1200.0, 84.0, 25.0   # the frame's views (/xdmf) and time series; each bead
XDMF_FRAME = 1000.0                                           # RUN.xdmf: one grid of text per frame
LOG_FRAME, LOG_BEAD_FRAME = 56.0, 84.0                        # RUN.h5.frames: step, time, 5 energies; 4 vectors
CHECKPOINT_BEAD = 1200.0                                      # RUN.h5.checkpoint: the State, the list and springs
DUMP_FRAME, DUMP_BEAD_FRAME = 300.0, 200.0                    # LIGGGHTS' dump: headers; 13 numbers as text a bead
OVERHEAD = 1.05                                               # chunk indices, Fletcher-32, HDF5's free space


def output_files(scene, out, *, engine: str = "numba", checkpointing: bool = True) -> list[tuple[Path, float]]:
    """(file, bytes) of every file a run of `scene` to `out` writes, scratch files included, all present at once at
    its end (the frame log or dump beside the H5MD being written from it): from the frames and the bead count."""
    from granval.physics import time_step
    out = Path(out)
    frames = time_step(scene).frames + 1          # the initial state is a frame too
    n = scene.particles.count
    chunk = max(1, min(64, int(4e6 // (24 * n))))   # trajectory.py's chunks of frames: whole ones are written
    stored = math.ceil(frames / chunk) * chunk
    files = [(out, OVERHEAD * (H5MD_FIXED + H5MD_BEAD * n + frames * H5MD_FRAME + stored * H5MD_BEAD_FRAME * n)),
             (out.with_suffix(".xdmf"), 2000 + frames * XDMF_FRAME)]
    if engine == "numba":
        files.append((out.with_name(out.name + ".frames"), frames * (LOG_FRAME + LOG_BEAD_FRAME * n)))
        if checkpointing:
            files.append((out.with_name(out.name + ".checkpoint"), 2 * (CHECKPOINT_BEAD * n + 4096)))
    else:   # the engine's text dump, in RUN.h5.liggghts/ (with restart files) or a scratch folder
        import tempfile
        folder = out.with_name(out.name + f".{engine}") if checkpointing else Path(tempfile.gettempdir())
        files.append((folder / "frames.dump", frames * (DUMP_FRAME + DUMP_BEAD_FRAME * n)))
        if checkpointing:
            files.append((folder / "restart", 2 * (CHECKPOINT_BEAD * n + 4096)))
    return files


def free_space(folder: Path) -> int:
    """Free bytes of the file system holding `folder` (its nearest existing parent)."""
    import shutil
    folder = Path(folder).absolute()
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    override = os.environ.get("GRANVAL_DISK_FREE")    # tests: pretend a smaller disk
    return int(override) if override else shutil.disk_usage(folder).free


def small_dt(scene) -> tuple[float, float] | None:
    """(dt, the dt the scene asks for: tau/N or [time] dt) when output_interval lowers dt more than SMALL_DT_FACTOR
    below it, else None."""
    from granval.physics import time_step
    ts = time_step(scene)
    wanted = scene.time.dt if scene.time.dt is not None else ts.collision_time / scene.time.steps_per_collision
    return (ts.dt, wanted) if wanted > SMALL_DT_FACTOR * ts.dt * (1 + 1e-9) else None


def check_work(scene, out, *, engine: str = "numba", checkpointing: bool = True, allow_small_dt: bool = False,
               disk_check: bool = True):
    """Refuse (SceneError, one line naming the field, the number and the limit) a run whose output_interval forces
    dt more than SMALL_DT_FACTOR below tau/N (unless `allow_small_dt`), or whose files would not fit the free space
    of their folders (unless not `disk_check`)."""
    from granval.physics import time_step
    from granval.scene import SceneError
    ts = time_step(scene)
    files = output_files(scene, out, engine=engine, checkpointing=checkpointing)
    total = sum(size for _, size in files)
    what = (f"{ts.frames} frames of {ts.steps_per_frame} step{'s' * (ts.steps_per_frame > 1)} "
            f"({ts.total_steps:.3g} steps), about {human(total)} of output")
    lowered = small_dt(scene)
    if lowered is not None and not allow_small_dt:
        dt, wanted = lowered
        name = "tau/N" if scene.time.dt is None else "[time] dt"
        raise SceneError(f"{scene.source}: [time] output_interval = {scene.time.output_interval:g} s forces dt = "
                         f"{dt:.3g} s, {wanted / dt:.3g}x below {name} = {wanted:.3g} s (the limit is "
                         f"{SMALL_DT_FACTOR:g}x): {what}; raise [time] output_interval to at least {wanted:.3g} s, "
                         "or pass --allow-small-dt")
    if not disk_check:
        return
    by_folder: dict[Path, float] = {}
    for path, size in files:
        by_folder[path.parent] = by_folder.get(path.parent, 0.0) + size
    for folder, size in by_folder.items():
        free = free_space(folder)
        if size > free:
            names = ", ".join(f"{p.name} {human(s)}" for p, s in files if p.parent == folder)
            raise SceneError(f"{out}: the run writes about {human(size)} into {folder} ({names}; {what}), more "
                             f"than its {human(free)} free; raise [time] output_interval "
                             f"(= {scene.time.output_interval:g} s) or shorten [time] duration (= "
                             f"{scene.time.duration:g} s), free space, or pass --no-disk-check")
