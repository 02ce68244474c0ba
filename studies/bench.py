"""`granval bench`: the same scenes in every engine, particle-steps per second, what each effect costs.

Scenes (all from one settled bed of scenes/bench_bed.toml, 10,000 beads of 3 mm, k_n = 1e5, dt = tau/50):
  bed-*        the bed with the slit closed by the settling floor (Section 2.4), a dense packing at rest
  channel-*    the slit open: the bed discharging (opened and run for 0.25 s first, so it flows), the periodic box
               recycling, the drag zone of Eq. 18 active
The effect table varies one thing at a time on the bed (frictionless < static < history; drag zone over the whole
bed; no walls; fixed particles), so a scene's cost can be read as "what it uses".

Throughput is particle-steps per second of the time stepping alone: the Numba engine's `advance` (after a warm-up
call, so compilation is excluded) and the peers' own "Loop time" (start-up and reading the data file excluded):
LIGGGHTS on 1 and 2 processes, LAMMPS on 1 process and, where the build has the OPENMP package's
`gran/hooke/history/omp` (`lmp -h`), on 1 process of 2 OpenMP threads (engine `lammps-omp`). The ratios are read
against the faster peer at each worker count.
Every number is the median of `repeats` measurements, taken in rounds that run each engine and worker count
of a scene once (`interleaved_rates`): the machine's 2 cores are shared, and a slow minute then weighs on every
column of a ratio, not on one.

Memory per particle (`memory_rows`, the rows memory-static and memory-history, column `bytes_per_particle`): the
peak resident memory of the one process that runs the bed at rest (the Numba engine's fresh Python process, a
peer's binary under a wrapper that reads its own peak with os.wait4), on ten beds side by side and on their lowest
fifth in the same box; the growth per particle added is the slope, so what a process holds at any count (the
executable, its libraries, the box's cells) drops out.

The bed is settled softly and coarsely (k_n = 1e4, N = 20: a fifth of the steps) and cached under a key of the
scene text alone: the bench needs a dense packing, not a bed bitwise tied to the current solver.
"""
from __future__ import annotations

import csv
import dataclasses
import hashlib
import json
import math
import os
import pickle
import shutil
import statistics
import subprocess
import sys
import tempfile
import time as wallclock
from pathlib import Path

import numpy as np

from granval.overrides import (closed, deeper, lowest, timed, with_bed, with_contact, with_drag_everywhere,
                               with_fixed_bottom, with_friction, with_normal_stiffness, with_settle, with_time,
                               without_walls)
from granval.scene import Scene, load_scene
from granval.scenes import scene_path

BENCH_SCENE = scene_path("bench_bed.toml")
COLUMNS = ("scene", "engine", "workers", "particles", "steps", "wall_s", "particle_steps_per_s", "repeats",
           "note", "bytes_per_particle")
# bytes_per_particle: memory_rows' slope (empty on the other rows); these rows' wall_s and particle_steps_per_s are
# their larger run's own loop time, one round: not a rate the ratios or granval plan read
MEMORY_ROWS = ("memory-static", "memory-history")


# --- the scenes ------------------------------------------------------------------------------------------------

def _soft(scene: Scene) -> Scene:
    """As the bench bed settles and starts to flow: k_n = 1e4, N = 20 (soft and coarse; the measurement is not)."""
    return with_time(with_normal_stiffness(scene, 1.0e4), steps_per_collision=20.0)


def settled_bed(cache: Path, *, count: int | None = None, log=print) -> Scene:
    """scenes/bench_bed.toml opened from its settled bed (settled once with k_n = 1e4, N = 20, then cached);
    with `count`, a bed of the lowest `count` particles of the sample, settled for a fifth of the time (quick)."""
    from granval.protocol.bed import load_state, save_state
    from granval.protocol.settling import settle
    scene = load_scene(BENCH_SCENE)
    if count is not None:
        scene = lowest(scene, count)
    key = hashlib.sha256(f"{scene.text}{count}".encode()).hexdigest()[:16]
    path = Path(cache) / f"bench_bed{'' if count is None else f'-{count}'}-{key}.settled.h5"
    if not path.exists():
        soft = _soft(scene)
        if count is not None:
            soft = with_settle(soft, duration=0.1)
        log(f"bench: settling the bench bed ({scene.particles.count} particles, once; a few minutes) ...")
        t0 = wallclock.perf_counter()
        state = settle(soft)
        save_state(path, state, dict(scene=scene.text))
        log(f"bench: settled in {wallclock.perf_counter() - t0:.0f} s, saved to {path}")
    state = load_state(path)
    return with_bed(scene, state, still=True)


def flowing(bed: Scene, cache: Path, *, duration: float = 0.25, log=print) -> Scene:
    """The bed discharging: the slit opened and run (softly and coarsely, as it was settled) for `duration` s with
    recycling and the drag zone, then cached; the channel-* scenes start from this flowing state, so their
    measurement has moving particles, neighbour rebuilds and a busy drag zone, not a bed at rest."""
    from granval.protocol.bed import load_state, save_state
    from granval.solver.engine import advance, angular_velocity, build_model, initial_state
    key = hashlib.sha256(f"{bed.text}{bed.particles.count}{duration}".encode()).hexdigest()[:16]
    path = Path(cache) / f"bench_flowing-{bed.particles.count}-{key}.h5"
    if not path.exists():
        soft = _soft(bed)
        log(f"bench: opening the bench bed and letting it flow for {duration:g} s (once; a minute or two) ...")
        t0 = wallclock.perf_counter()
        model = build_model(soft)
        state = initial_state(model)
        advance(model, state, int(round(duration / model.timestep.dt)))
        free = ~model.fixed
        save_state(path, dict(position=state.x, velocity=state.v, angular_velocity=angular_velocity(model, state),
                              radius=model.radius, fixed=model.fixed, time=duration,
                              max_speed=float(np.sqrt((state.v[free] ** 2).sum(axis=1)).max()), rested=False),
                   dict(scene=bed.text))
        log(f"bench: flowing state after {wallclock.perf_counter() - t0:.0f} s, saved to {path}")
    state = load_state(path)
    return with_bed(bed, state)





def scene_set(bed: Scene, quick: bool, flow: Scene | None = None) -> dict[str, Scene]:
    """name -> scene. The throughput scenes first, then the effect table (one change at a time on bed-static).
    `flow`: the bed discharging (`flowing`) for the channel-* scenes; without it they start from the bed at rest."""
    static = closed(bed)
    flow = bed if flow is None else flow
    scenes = {
        "bed-static": static,
        "bed-history": with_contact(static, tangential="history"),
        "bed-frictionless": with_friction(static, 0.0),
        "channel-static": flow,
        "channel-history": with_contact(flow, tangential="history"),
        "channel-frictionless": with_friction(flow, 0.0),
        "bed-static-drag": with_drag_everywhere(static, load_scene(BENCH_SCENE).drag),
        "bed-static-nowalls": without_walls(static),
        "bed-static-fixed": with_fixed_bottom(static),
    }
    if quick:
        scenes = {k: s for k, s in scenes.items() if k in ("bed-static", "channel-history", "bed-frictionless")}
    return scenes





# --- measurements ----------------------------------------------------------------------------------------------

def numba_run(model, steps: int, threads: int) -> tuple[float, dict]:
    """(wall s, profile) of one timed run of `steps` Numba steps on `threads` threads, from the scene's start."""
    import numba
    from granval.solver.engine import advance, initial_state
    numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
    state = initial_state(model)
    advance(model, state, 2)  # compiled and warm
    first = contacts_now(model, state)
    t0 = wallclock.perf_counter()
    advance(model, state, steps)
    wall = wallclock.perf_counter() - t0
    count = len(state.x)
    return wall, dict(rebuilds=state.rebuilds, neighbours_per_particle=len(state.nbr[1]) / count,
                      contacts_first=first / count, contacts_last=contacts_now(model, state) / count)


def interleaved_rates(scene: Scene, steps: int, threads: list[int], ranks: list[int], repeats: int,
                      lammps=()) -> dict:
    """{("numba", threads), ("liggghts", ranks) or `lammps`'s (engine, workers): (median wall s, median
    particle-steps/s, info)}, from `repeats` rounds, each running every engine and worker count once, one after
    the other: the machine's 2 cores are shared, and a neighbour that slows them for a minute then slows every
    column of a ratio alike, not only the one measured back to back in that minute. `lammps`: ("lammps", 1) for
    one process, ("lammps-omp", T) for one process of T OpenMP threads."""
    from granval.solver.engine import build_model
    model = build_model(scene)
    walls: dict = {}
    infos: dict = {}
    with tempfile.TemporaryDirectory(prefix="granval-bench-") as tmp:
        for r in range(repeats):
            for t in threads:
                wall, infos["numba", t] = numba_run(model, steps, t)
                walls.setdefault(("numba", t), []).append(wall)
            for k in ranks:
                wall, infos["liggghts", k] = liggghts_run(scene, Path(tmp) / f"run{r}-{k}.h5", k)
                walls.setdefault(("liggghts", k), []).append(wall)
            for engine, workers in lammps:
                wall, infos[engine, workers] = lammps_run(scene, Path(tmp) / f"lmp{r}-{engine}-{workers}.h5",
                                                          workers if engine == "lammps-omp" else 0)
                walls.setdefault((engine, workers), []).append(wall)
    count = scene.particles.count
    return {key: (statistics.median(w), steps * count / statistics.median(w), infos[key]) for key, w in walls.items()}


def contacts_now(model, state) -> int:
    """Touching list entries (each free pair twice) in the state: what a scene's pair work is made of. Shown
    beside each rate, because a scene can lose its contacts while it is timed: the bed without walls falls
    apart within a few hundred steps (48,812 -> 630 touching entries in its first 500), so its rate measures the
    list and the integration, not the contact law."""
    return int(model.kernels.touching(state.x, model.bodies, state.nbr[0], state.nbr[1], model.field))


# run_external's options for the bench's runs: a scratch folder, no checkpoints, no progress, nothing said
_EXTERNAL_OPTIONS = dict(progress=False, scene_path="", ranks=1, keep_folder=None, checkpoint_frames=None,
                         checkpoint_seconds=None, resume=False, say=lambda *a: None, attrs=None, launcher=None)

# An engine's binary started as the one child of this small process, which waits for it with os.wait4 and writes
# that child's own peak resident memory (ru_maxrss, kB) to REPORT. RUSAGE_CHILDREN would give the largest of every
# child the bench reaped so far, and a child of the bench's own (large) process starts from that process's pages:
# Linux carries a process's high-water mark across exec, so the peak is at least the RSS of what forked it, here
# this wrapper's (a few MB: `wrapper_floor`), never the bench's.
_PEAK_WRAPPER = """#!{python} -IS
import os, sys
pid = os.fork()
if pid == 0:
    import ctypes
    ctypes.CDLL(None).prctl(1, 9)   # PR_SET_PDEATHSIG, SIGKILL: the engine dies with the run that started it
    os.execv({binary!r}, [{binary!r}] + sys.argv[1:])
_, status, usage = os.wait4(pid, 0)
with open({report!r}, "w") as f:
    f.write(str(usage.ru_maxrss * 1024))
code = os.waitstatus_to_exitcode(status)
sys.exit(code if code >= 0 else 128 - code)
"""


def peak_wrapper(folder: Path, binary: str, key: str = "run") -> tuple[Path, Path]:
    """(an executable that runs `binary` with its own arguments as its one child, the file it writes that child's
    peak resident bytes to, `_peak_of`), both in `folder`."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    handle, name = tempfile.mkstemp(prefix=f"{key}-", suffix=".peak", dir=folder)
    os.close(handle)
    report = Path(name)
    script = report.with_suffix(".py")
    script.write_text(_PEAK_WRAPPER.format(python=sys.executable, binary=binary, report=str(report)))
    script.chmod(0o755)
    return script, report


def measured_engine(engine, folder: Path, binary: str | None = None):
    """(`engine` whose binary runs under the peak-measuring wrapper, the file the wrapper writes the peak to): an
    external.Engine with another `find_binary`, so external.run_external launches it as it launches any run
    (stdbuf, the deck, its output read line by line); one process only (ranks 1: a launcher's ranks would share
    the file). `binary`: the program to wrap (default the engine's own)."""
    script, report = peak_wrapper(folder, binary or engine.find_binary(), engine.key)
    return dataclasses.replace(engine, find_binary=lambda: str(script)), report


def _peak_of(report: Path) -> int:
    """The peak resident bytes the wrapper wrote (and its files removed)."""
    peak = int(Path(report).read_text())
    Path(report).unlink()
    Path(report).with_suffix(".py").unlink(missing_ok=True)
    return peak


def liggghts_run(scene: Scene, out: Path, ranks: int) -> tuple[float, dict]:
    """(LIGGGHTS' own loop time, info) of one run of the scene on `ranks` processes; on one, the info's `peak_rss`
    is that process's own peak resident memory in bytes (`measured_engine`), else None."""
    from granval import external
    from granval.liggghts_inputs.render import render_scene
    from granval.liggghts_inputs.runner import ENGINE, run_liggghts
    if ranks > 1:
        meta = run_liggghts(scene, out, progress=False, ranks=ranks)
        return meta["wall_s"], dict(peak_rss=None, processors=meta["processors"])
    engine, report = measured_engine(ENGINE, Path(out).parent)
    meta = external.run_external(engine, render_scene, scene, Path(out), **_EXTERNAL_OPTIONS)
    return meta["wall_s"], dict(peak_rss=_peak_of(report), processors=meta["processors"])


def lammps_omp_available() -> bool:
    """Whether this LAMMPS build has the OPENMP package's granular pair styles (`lmp -h` lists
    gran/hooke/history/omp)."""
    from granval.lammps_inputs.runner import find_lmp
    listing = subprocess.run([find_lmp(), "-h"], capture_output=True, text=True, stdin=subprocess.DEVNULL).stdout
    return "gran/hooke/history/omp" in listing.split()


def _omp_render(threads: int):
    """LAMMPS' deck renderer with `package omp T` and `suffix omp` put first: every style that has an /omp
    version (the pair styles under hybrid, nve/sphere) runs it on T threads of one process."""
    from granval.lammps_inputs.render import render_scene

    def render(scene, folder, **options):
        rendered = render_scene(scene, folder, **options)
        deck = Path(folder) / rendered.deck
        deck.write_text(f"package omp {threads}\nsuffix omp\n" + deck.read_text())
        return rendered
    return render


def lammps_run(scene: Scene, out: Path, omp_threads: int = 0) -> tuple[float, dict]:
    """(LAMMPS' own loop time, info) of one run of the scene on one process, with `omp_threads` OpenMP threads
    (the /omp styles) or without the OPENMP package (0); the info's `peak_rss`: that process's own peak resident
    memory in bytes (`measured_engine`)."""
    from granval import external
    from granval.lammps_inputs.render import render_scene
    from granval.lammps_inputs.runner import ENGINE
    engine, report = measured_engine(ENGINE, Path(out).parent)
    meta = external.run_external(engine, _omp_render(omp_threads) if omp_threads else render_scene, scene,
                                 Path(out), **_EXTERNAL_OPTIONS)
    return meta["wall_s"], dict(peak_rss=_peak_of(report), omp_threads=omp_threads)


def profile(scene: Scene, steps: int, threads: int) -> dict:
    """Seconds per step of the parts of a Verlet step, measured separately (the force kernel, its pair work and
    its body-and-wall work, the neighbour rebuild, the per-particle Verlet passes, the wall candidates), the
    per-call Python overhead of `engine.advance`, and the pair work per listed pair and per contact
    (`pair_ns_per_entry`, `pair_ns_per_contact`, in seconds like the rest)."""
    import numba
    from granval.solver.data import Springs
    from granval.solver.engine import advance, build_model, initial_state, rebuild
    from granval.solver.neighbours import list_gaps, max_displacement_squared
    numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
    m = build_model(scene)
    s = initial_state(m)
    k = m.kernels
    advance(m, s, 2)
    n = max(1, steps // 4)
    out = {}
    start, entries, shear = s.nbr
    # the entries, the springs' marks and the entries the overlap test reads as Verlet's steps have them
    # (`kernels.advance`), so the pair work is the steps' own
    held = k.held_springs(shear)
    gap = list_gaps(s.x_built, m.radius, m.box_len, start, entries)
    contacts = k.contacts_for(start, entries, m.bodies.fixed, gap)
    moved = np.sqrt(max_displacement_squared(s.x, s.x_built, m.fixed, m.box_len))
    contacts = k.nearer(contacts, gap, held, moved, k.NEAR_ROOM * m.skin)
    walls = m.walls(s.x_built)
    springs = Springs(shear, shear, np.zeros((0, 3)), s.wall_shear, s.wall_shear, np.zeros((0, 0, 3)), held)
    energy = np.zeros((len(s.x), 3))

    def forces(parts, times):
        k.repeat_forces(times, parts, s.x, s.v, s.w, m.bodies, contacts, walls, springs, m.law, m.field, s.force,
                        s.torque, energy)
    for parts, name in ((k.PAIRS, "pairs_s"), (k.BODY_AND_WALLS, "body_and_walls_s"), (k.ALL, "force_kernel_s")):
        forces(parts, 1)  # compiled (or loaded) outside the measurement
        t0 = wallclock.perf_counter()
        forces(parts, n)
        out[name] = (wallclock.perf_counter() - t0) / n
    out["pair_ns_per_entry_s"] = out["pairs_s"] / max(1, len(entries))
    out["pair_ns_per_contact_s"] = out["pairs_s"] / max(1, k.touching(s.x, m.bodies, start, entries, m.field))
    # a run rebuilds again and again: the first call, which also pays the first touch of the list's fresh memory
    # (three times a later one here), is left out, and the median of the others taken
    rebuild(m, s)
    times = []
    for _ in range(7):
        t0 = wallclock.perf_counter()
        rebuild(m, s)  # the same positions: the same list (its springs carried over by entry)
        times.append(wallclock.perf_counter() - t0)
    out["rebuild_s"] = statistics.median(times)
    v_eval, w_eval = np.empty_like(s.v), np.empty_like(s.w)
    t0 = wallclock.perf_counter()
    for _ in range(n):  # dt = 0: the passes' cost without moving anything; a step's closing kick is the next one's
        k.kick_drift(0.0, s.x, s.v, s.w, s.image, s.force, s.torque, m.bodies, m.field, s.x_built, v_eval, w_eval,
                     True)
    out["verlet_passes_s"] = (wallclock.perf_counter() - t0) / n
    t0 = wallclock.perf_counter()
    for _ in range(n):
        k.wall_candidates(s.x_built, m.radius, m.fixed, m.planes, m.segments, m.skin)
    out["wall_candidates_s"] = (wallclock.perf_counter() - t0) / n
    t0 = wallclock.perf_counter()
    advance(m, s, steps)
    whole = (wallclock.perf_counter() - t0) / steps
    out["step_s"] = whole
    t0 = wallclock.perf_counter()
    for _ in range(20):
        advance(m, s, 0)
    out["python_per_call_s"] = (wallclock.perf_counter() - t0) / 20
    return out


# --- compile time and memory (in fresh processes) ----------------------------------------------------------------

_START_SCRIPT = """
import json, sys, time
t0 = time.perf_counter()
import numpy as np
from granval.studies.bench import settled_bed
from granval.overrides import closed, lowest
from granval.solver.engine import advance, build_model, initial_state
bed = settled_bed(sys.argv[1], count=1000 if sys.argv[4] == "1" else None, log=lambda *a: None)
scene = closed(lowest(bed, int(sys.argv[2])))
t1 = time.perf_counter()
model = build_model(scene)
state = initial_state(model)
advance(model, state, 1)
t2 = time.perf_counter()
advance(model, state, int(sys.argv[3]))
arrays = [state.x, state.v, state.w, state.image, state.force, state.torque, state.x_built, state.wall_shear,
          *state.nbr, model.radius, model.mass, model.inv_mass, model.inv_inertia, model.fixed]
print(json.dumps(dict(start_s=t2 - t0, compile_s=t2 - t1, state_bytes=sum(a.nbytes for a in arrays))))
"""


def start_up(cache: Path, particles: int, cold: bool, quick: bool, steps: int = 2) -> dict:
    """A fresh Python process building the bed-static kernels and taking one step: cold (empty kernel and Numba
    caches, so everything compiles) or warm (caches filled). start_s counts the imports too; peak_rss is that
    process's own peak resident bytes (`peak_wrapper`)."""
    env = dict(os.environ)
    if cold:
        fresh = Path(tempfile.mkdtemp(prefix="granval-cold-"))
        env["GRANVAL_KERNEL_CACHE"] = str(fresh / "kernels")
        env["NUMBA_CACHE_DIR"] = str(fresh / "numba")
    with tempfile.TemporaryDirectory(prefix="granval-bench-") as folder:
        script, report = peak_wrapper(Path(folder), sys.executable, "start")   # its own peak, not the bench's
        t0 = wallclock.perf_counter()
        out = subprocess.run([str(script), "-c", _START_SCRIPT, str(cache), str(particles), str(steps),
                              str(int(quick))], env=env, capture_output=True, text=True, check=True)
        result = json.loads(out.stdout.strip().splitlines()[-1])
        result["process_s"] = wallclock.perf_counter() - t0
        result["peak_rss"] = _peak_of(report)
    return result


# --- memory per particle (each engine's own process, the slope over two bed sizes) -------------------------------

MEMORY_STEPS = 50     # steps of each memory run: the bed's contacts made, their springs held, its list built
MEMORY_COPIES = 10    # the larger bed: this many copies of the bed side by side (overrides.deeper)
MEMORY_SHARE = 5      # the smaller bed: the lowest fifth of the larger one's particles, in the same box
MEMORY_ENGINES = ("numba", "liggghts", "lammps")

_NUMBA_PEAK_SCRIPT = """
import json, pickle, sys
from pathlib import Path
from granval.solver.engine import run_scene
scene = pickle.loads(Path(sys.argv[1]).read_bytes())
meta = run_scene(scene, Path(sys.argv[2]), progress=False, say=lambda *a: None)
print(json.dumps(dict(wall_s=meta["run_seconds"])))
"""


def memory_slope(small: tuple[int, float], large: tuple[int, float]) -> float:
    """Bytes per particle from two runs' (particles, peak resident bytes): (M2 - M1) / (N2 - N1). What a run holds
    whatever its size (the executable, its libraries, Python and the compiled kernels) is in both peaks and drops
    out; ValueError for equal particle counts."""
    (n1, m1), (n2, m2) = small, large
    if n1 == n2:
        raise ValueError(f"memory_slope: both runs have {n1} particles; the slope needs two sizes")
    return (float(m2) - float(m1)) / (n2 - n1)


def numba_peak(scene: Scene, folder: Path, threads: int = 1) -> tuple[int, float]:
    """(peak resident bytes, run s) of a fresh Python process running `scene` in the Numba engine on `threads`
    threads (`run_scene`, its trajectory written), imports and kernels included: under `peak_wrapper` too, since
    a process started from the bench's own would carry the bench's high-water mark (its RUSAGE_SELF would)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"scene-{scene.particles.count}.pickle"
    path.write_bytes(pickle.dumps(scene))
    script, report = peak_wrapper(folder, sys.executable, "numba")
    env = dict(os.environ, NUMBA_NUM_THREADS=str(threads))
    out = subprocess.run([str(script), "-c", _NUMBA_PEAK_SCRIPT, str(path), str(folder / "run.h5")], env=env,
                         capture_output=True, text=True)
    peak = _peak_of(report)
    for name in ("run.h5", "run.xdmf", path.name):
        (folder / name).unlink(missing_ok=True)
    if out.returncode != 0:
        raise RuntimeError(f"the Numba memory run of {scene.particles.count} particles failed:\n{out.stderr[-2000:]}")
    return peak, float(json.loads(out.stdout.strip().splitlines()[-1])["wall_s"])


def engine_peak(engine: str, scene: Scene, folder: Path) -> tuple[int, float]:
    """(peak resident bytes, own loop or run s) of the one process that ran `scene` in `engine` (numba,
    liggghts, lammps), one worker: the Numba engine's fresh Python process, a peer's binary."""
    folder = Path(folder)
    if engine == "numba":
        return numba_peak(scene, folder)
    folder.mkdir(parents=True, exist_ok=True)
    out = folder / f"{engine}-{scene.particles.count}.h5"
    wall, info = liggghts_run(scene, out, 1) if engine == "liggghts" else lammps_run(scene, out)
    for path in (out, out.with_suffix(".xdmf")):
        path.unlink(missing_ok=True)
    return info["peak_rss"], wall


def wrapper_floor(folder: Path) -> int:
    """The least peak `peak_wrapper` can report: that of `true`, the wrapper's own pages that Linux
    carries across its child's exec. A run's peak above it is the run's own."""
    script, report = peak_wrapper(folder, shutil.which("true"))
    subprocess.run([str(script)], check=True)
    return _peak_of(report)


def memory_rows(bed: Scene, folder: Path, *, copies: int = MEMORY_COPIES, share: int = MEMORY_SHARE,
                steps: int = MEMORY_STEPS, engines=MEMORY_ENGINES, say=print) -> list[dict]:
    """Memory per particle of every engine and model (static, history) on the bed at rest (the slit closed): each
    the slope (`memory_slope`) of one process's peak resident memory between `copies` beds side by side and the
    lowest 1/`share` of their particles in the same box (so what grows with the box, cells and bins, drops out
    with the executable), `steps` steps each; the bench CSV's rows memory-static and memory-history,
    `bytes_per_particle` the slope, `particles` the larger bed's, the two peaks in the note (beside them for the
    Numba engine the figure granval/limits.py computes). An engine that cannot run the bed is left out (said)."""
    from granval.effects import effects_of
    from granval.lammps_inputs.render import LammpsError
    from granval.limits import bytes_per_particle
    from granval.liggghts_inputs.render import LiggghtsError
    static = closed(bed)
    rows = []
    for model, scene in (("static", static), ("history", with_contact(static, tangential="history"))):
        large = timed(deeper(scene, copies), steps)
        small = lowest(large, large.particles.count // share)
        n1, n2 = small.particles.count, large.particles.count
        for engine in engines:
            if engine == "numba":
                numba_peak(small, folder)                # kernels compiled into the cache: both runs load them
            try:
                (m1, _), (m2, wall) = engine_peak(engine, small, folder), engine_peak(engine, large, folder)
            except (LiggghtsError, LammpsError) as err:  # a deck the peer cannot run, or a binary it lacks
                say(f"bench: memory-{model}: {engine} left out ({str(err).splitlines()[-1]})")
                continue
            slope = memory_slope((n1, m1), (n2, m2))
            note = (f"peak RSS {m1 / 2**20:.1f} MiB at {n1} and {m2 / 2**20:.1f} MiB at {n2} particles (the "
                    f"engine's own process)")
            if engine == "numba":
                fx = effects_of(large)
                computed = bytes_per_particle(rotation=fx.rotation, history=fx.history,
                                              walls=len(large.planes) + len(large.segments), skin=large.skin)
                note += f"; granval/limits computes {computed:.0f} B/particle"
            rows.append(dict(scene=f"memory-{model}", engine=engine, workers=1, particles=n2, steps=steps,
                             wall_s=wall, particle_steps_per_s=n2 * steps / wall, repeats=1,
                             bytes_per_particle=slope, note=note))
    return rows


# --- what a step and a stored frame cost beyond the particle-steps (the plan's fixed costs, studies/cost.py) ------

# wall_s / steps: seconds per step; seconds a run costs once; seconds per stored frame at `particles`
COST_ROWS = ("step-cost", "run-cost", "frame-cost")


def lattice_scene(count: int, *, steps_per_frame: int, frames: int, dt: float = 1.0e-6) -> Scene:
    """`count` beads of 3 mm on a cubic lattice 1.2 D apart above a floor, falling (the switches of
    scenes/bounce.toml: history friction, one plane, gravity), `frames` frames of `steps_per_frame` steps of dt."""
    from granval.scene import parse_scene
    side = max(1, int(math.ceil(count ** (1.0 / 3.0))))
    lines = ["[material]", "density = 2600.0", "restitution = 0.97", "friction = 0.092", "[contact]",
             "normal_stiffness = 1.0e5", 'tangential = "history"', "[time]", f"dt = {dt!r}",
             f"output_interval = {steps_per_frame * dt!r}", f"duration = {frames * steps_per_frame * dt!r}",
             "[gravity]", "acceleration = [0.0, -9.81, 0.0]",
             "[[walls.plane]]", "point = [0.0, 0.0, 0.0]", "normal = [0.0, 1.0, 0.0]"]
    for k in range(count):
        i, j, m = k % side, (k // side) % side, k // (side * side)
        lines += ["[[particles]]", f"position = [{0.0036 * i!r}, {0.0020 + 0.0036 * m!r}, {0.0036 * j!r}]",
                  "radius = 0.0015"]
    return parse_scene("\n".join(lines) + "\n", f"lattice-{count}.toml")


def cost_rows(*, steps: int = 20000, frames: int = 2000, counts=(4, 1000), repeats: int = 3) -> list[dict]:
    """The Numba engine's fixed cost of a step (4 beads: the loop, the guards, the list's checks) and the cost of a
    stored frame at each bead count (the frame's energies, its record in the frame log, its share of the H5MD
    written at the end): a run of `frames` frames against the same steps advanced without frames (medians)."""
    from granval.solver.engine import advance, build_model, initial_state, run_scene
    import numba
    rows = []
    threads = numba.get_num_threads()        # as the engine runs it (scenes below PARALLEL_FROM: one thread)
    for count in counts:
        n_steps = steps if count <= 10 else max(frames, steps // 20)
        scene = lattice_scene(count, steps_per_frame=max(1, n_steps // frames), frames=min(frames, n_steps))
        model = build_model(scene)
        ts = model.timestep
        single = lattice_scene(count, steps_per_frame=ts.total_steps, frames=1)   # the same steps, 2 frames
        bare, framed, once = [], [], []
        with tempfile.TemporaryDirectory(prefix="granval-bench-") as tmp:
            for r in range(repeats):
                state = initial_state(model)
                advance(model, state, 2)
                t0 = wallclock.perf_counter()
                advance(model, state, ts.total_steps)
                bare.append(wallclock.perf_counter() - t0)
                for sc, walls in ((scene, framed), (single, once)):
                    t0 = wallclock.perf_counter()
                    meta = run_scene(sc, Path(tmp) / f"run{r}.h5", progress=False, say=lambda *a: None)
                    walls.append(wallclock.perf_counter() - t0 - meta["compile_seconds"])
        step_s, run_s, once_s = statistics.median(bare), statistics.median(framed), statistics.median(once)
        if count <= 10:
            rows.append(dict(scene="step-cost", engine="numba", workers=threads, particles=count,
                             steps=ts.total_steps, wall_s=step_s, particle_steps_per_s=count * ts.total_steps / step_s,
                             repeats=repeats, note=f"seconds per step: {step_s / ts.total_steps:.3g}"))
            rows.append(dict(scene="run-cost", engine="numba", workers=threads, particles=count, steps=1,
                             wall_s=max(once_s - step_s, 1e-6), particle_steps_per_s=count * ts.total_steps / once_s,
                             repeats=repeats, note="seconds a run costs once: its files opened, written, renamed "
                                                   "(and its first and last frame)"))
        extra = max(run_s - once_s, 1e-6)   # (a difference of medians: never below zero)
        rows.append(dict(scene="frame-cost", engine="numba", workers=threads, particles=count, steps=ts.frames - 1,
                         wall_s=extra, particle_steps_per_s=count * ts.total_steps / run_s, repeats=repeats,
                         note=f"seconds per stored frame of {count} beads: {extra / (ts.frames - 1):.3g}"))
    return rows


# --- the whole bench -----------------------------------------------------------------------------------------

def lammps_refuses(scene: Scene) -> str:
    """Why LAMMPS cannot run the scene, or "" when it can: its renderer's one-line refusal, else the ERROR line of
    one step run (e.g. a style this LAMMPS build lacks, or a wall its deck cannot express)."""
    from granval.lammps_inputs.render import LammpsError
    from granval.lammps_inputs.runner import run_lammps
    with tempfile.TemporaryDirectory(prefix="granval-bench-") as folder:
        try:
            run_lammps(timed(scene, 1), Path(folder) / "probe.h5", progress=False, say=lambda *a: None)
        except LammpsError as err:
            errors = [line for line in str(err).splitlines() if "ERROR" in line]
            return (errors or str(err).splitlines())[0]
    return ""


def run_bench(*, quick: bool = False, out: Path | None = None, cache: Path = Path("runs/bench/states"),
              steps: int | None = None, repeats: int | None = None, liggghts: bool = True, lammps: bool = True,
              say=print) -> list[dict]:
    """Measure everything, print the tables, write `out` (CSV, one row per measurement); returns the rows.
    `liggghts`, `lammps`: run that peer too (LAMMPS on one process, and of 2 OpenMP threads where LIGGGHTS runs
    2 ranks and the build has the /omp styles)."""
    import numba
    steps = steps or (200 if quick else 2000)
    repeats = repeats or (1 if quick else 3)
    bed = settled_bed(cache, count=1000 if quick else None, log=say)
    scenes = scene_set(bed, quick, flowing(bed, cache, duration=0.05 if quick else 0.25, log=say))
    rows: list[dict] = []

    def add(scene_name, engine, workers, scene, wall, rate, note=""):
        rows.append(dict(scene=scene_name, engine=engine, workers=workers, particles=scene.particles.count,
                         steps=steps_of[scene_name], wall_s=wall, particle_steps_per_s=rate, repeats=repeats,
                         note=note))

    steps_of = {name: steps for name in scenes}
    threads = [1, 2] if numba.config.NUMBA_NUM_THREADS >= 2 else [1]
    omp = lammps and lammps_omp_available()

    def lammps_runs(name, scene, both):
        """LAMMPS' (engine, workers) for a scene: one process, and 2 OpenMP threads with `both`; none where its
        deck cannot express the scene (said)."""
        if not lammps:
            return []
        why = lammps_refuses(scene)
        if why:
            say(f"bench: {name}: LAMMPS left out ({why})")
            return []
        return [("lammps", 1)] + ([("lammps-omp", 2)] if both and omp else [])

    for name, scene in scenes.items():
        scene = timed(scene, steps)
        # the effect-table scenes (bed-static-*) with one process only: the time is spent where it matters
        both = not (quick or name.startswith("bed-static-"))
        ranks = ([1, 2] if both else [1]) if liggghts else []
        peers = lammps_runs(name, scene, both)
        measured = interleaved_rates(scene, steps, threads, ranks, repeats, peers)
        for t in threads:
            wall, rate, info = measured["numba", t]
            add(name, "numba", t, scene, wall, rate,
                f"{info['neighbours_per_particle']:.1f} listed partners/particle, {info['rebuilds']} rebuilds, "
                f"contacts/particle {info['contacts_first']:.2f} -> {info['contacts_last']:.2f}")
        for k in ranks:
            wall, rate, info = measured["liggghts", k]
            # the deck's processors grid: the one that balances the beads (render.processor_grid)
            add(name, "liggghts", k, scene, wall, rate, f"processors {info['processors']}" if k > 1 else "")
        for engine, workers in peers:
            wall, rate, _ = measured[engine, workers]
            add(name, engine, workers, scene, wall, rate, LAMMPS_NOTES[engine].format(workers=workers))
    # cost growth with the particle count: 1k and 10k beds cut from the bed, 100k as ten beds side by side
    sizes = {"1k": None} if quick else {"1k": 1000, "10k": None, "100k": 10}
    static = closed(bed)
    for label, size in sizes.items():
        scene = deeper(static, size) if label == "100k" else lowest(static, size) if size else static
        n_steps = steps if label != "100k" else max(50, steps // 10)
        name = f"size-{label}"
        steps_of[name] = n_steps
        scene = timed(scene, n_steps)
        peers = lammps_runs(name, scene, False)
        measured = interleaved_rates(scene, n_steps, threads, [1] if liggghts else [], repeats, peers)
        for t in threads:
            wall, rate, _ = measured["numba", t]
            add(name, "numba", t, scene, wall, rate)
        if liggghts:
            wall, rate, _ = measured["liggghts", 1]
            add(name, "liggghts", 1, scene, wall, rate)
        for engine, workers in peers:
            wall, rate, _ = measured[engine, workers]
            add(name, engine, workers, scene, wall, rate, LAMMPS_NOTES[engine].format(workers=workers))
    # where a step's time goes (1 thread): the profile behind the throughput numbers
    for name in ("bed-static", "bed-history", "channel-history"):
        if name not in scenes:
            continue
        parts = profile(timed(scenes[name], steps), steps, 1)
        for part, seconds in parts.items():
            key = f"profile:{name}:{part.removesuffix('_s')}"
            steps_of[key] = 1
            rows.append(dict(scene=key, engine="numba", workers=1, particles=scenes[name].particles.count, steps=1,
                             wall_s=seconds, particle_steps_per_s=scenes[name].particles.count / seconds,
                             repeats=1, note="seconds per step of this part"))
    # what a step and a stored frame cost beyond the particle-steps (granval plan's fixed costs)
    rows += cost_rows(steps=2000 if quick else 20000, frames=200 if quick else 2000, repeats=repeats)
    # compile time and memory
    for cold in ((False,) if quick else (True, False)):  # quick: no cold compile (a minute or more)
        info = start_up(cache, 1000 if quick else 10000, cold, quick)
        name = "compile-cold" if cold else "compile-warm"
        steps_of[name] = 1
        rows.append(dict(scene=name, engine="numba", workers=numba.config.NUMBA_NUM_THREADS,
                         particles=1000 if quick else 10000, steps=1, wall_s=info["start_s"],
                         particle_steps_per_s=(1000 if quick else 10000) / info["start_s"], repeats=1,
                         note=f"kernels compiled/loaded in {info['compile_s']:.2f} s; process "
                              f"{info['process_s']:.2f} s; peak RSS {info['peak_rss'] / 2**20:.0f} MiB; "
                              f"solver arrays {info['state_bytes'] / (1000 if quick else 10000):.0f} B/particle"))
    # memory per particle: each engine's own process, the slope from the bed to MEMORY_COPIES beds side by side
    engines = ("numba",) + (("liggghts",) if liggghts else ()) + (("lammps",) if lammps else ())
    with tempfile.TemporaryDirectory(prefix="granval-bench-memory-") as folder:
        rows += memory_rows(bed, Path(folder), engines=engines, say=say)
    if out is not None:
        write_csv(rows, out)
    say(format_tables(rows))
    return rows


LAMMPS_NOTES = {"lammps": "1 process, gran/hooke(/history)",
                "lammps-omp": "1 process x {workers} OpenMP threads, gran/hooke(/history)/omp"}


def write_csv(rows: list[dict], out: Path):
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    with open(out, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=COLUMNS)
        writer.writeheader()
        for row in rows:
            writer.writerow({k: row.get(k, "") for k in COLUMNS})


def best_peer(rate: dict, scene: str, workers: int) -> tuple[float | None, str]:
    """(rate, letter) of the faster peer of `scene` at `workers`: LIGGGHTS (L) on that many ranks, LAMMPS (M) on
    one process (1) or of that many OpenMP threads (2 and more); (None, "") when neither ran."""
    lammps = ("lammps", 1) if workers == 1 else ("lammps-omp", workers)
    found = [(r, letter) for r, letter in ((rate.get((scene, "liggghts", workers)), "L"),
                                           (rate.get((scene, *lammps)), "M")) if r]
    return max(found) if found else (None, "")


def format_tables(rows: list[dict]) -> str:
    """Throughput per scene (M particle-steps/s) with the Numba/best-peer ratios, then the effect costs."""
    rate = {(r["scene"], r["engine"], r["workers"]): r["particle_steps_per_s"] for r in rows}
    names = list(dict.fromkeys(r["scene"] for r in rows if not r["scene"].startswith(("compile", "profile"))
                               and r["scene"] not in COST_ROWS + MEMORY_ROWS))
    lines = ["", "throughput, M particle-steps/s (median of repeats; LIGGGHTS and LAMMPS: their own loop time); "
                 "n/p: Numba over the faster peer at the same workers (L LIGGGHTS, M LAMMPS; 2 workers: 2 ranks "
                 "or 2 OpenMP threads)",
             f"{'scene':22} {'particles':>9} {'numba 1':>8} {'numba 2':>8} {'lig 1':>7} {'lig 2':>7} "
             f"{'lmp 1':>7} {'omp 2':>7} {'n1/p1':>7} {'n2/p2':>7} {'n2/n1':>6}"]
    count = {r["scene"]: r["particles"] for r in rows}
    fmt = lambda x: f"{x / 1e6:.2f}" if x else "-"
    ratio = lambda a, b: f"{a / b:.2f}" if a and b else "-"
    for name in names:
        n1, n2 = rate.get((name, "numba", 1)), rate.get((name, "numba", 2))
        l1, l2 = rate.get((name, "liggghts", 1)), rate.get((name, "liggghts", 2))
        m1, m2 = rate.get((name, "lammps", 1)), rate.get((name, "lammps-omp", 2))
        (p1, w1), (p2, w2) = best_peer(rate, name, 1), best_peer(rate, name, 2)
        lines.append(f"{name:22} {count[name]:9d} {fmt(n1):>8} {fmt(n2):>8} {fmt(l1):>7} {fmt(l2):>7} "
                     f"{fmt(m1):>7} {fmt(m2):>7} {ratio(n1, p1) + w1 * bool(n1):>7} "
                     f"{ratio(n2, p2) + w2 * bool(n2):>7} "
                     f"{ratio(n2, n1):>6}")
    base = rate.get(("bed-static", "numba", 1))
    effects = [n for n in names if n.startswith("bed-")]
    if base and len(effects) > 1:
        lines += ["", "what each effect costs (Numba, 1 thread; time per particle-step relative to bed-static)"]
        for name in effects:
            r = rate.get((name, "numba", 1))
            extra = ""
            for engine, label in (("liggghts", "LIGGGHTS"), ("lammps", "LAMMPS")):
                peer, peer_base = rate.get((name, engine, 1)), rate.get(("bed-static", engine, 1))
                extra += f"   {label}: {peer_base / peer:.2f}" if peer and peer_base else ""
            lines.append(f"  {name:22} {base / r:5.2f}{extra}")
    profiled = [r for r in rows if r["scene"].startswith("profile:")]
    if profiled:
        lines += ["", "where a step goes (Numba, 1 thread; ms per step; force kernel = pairs + body and walls;"
                      " the pair work in ns per listed pair and per contact)"]
        for scene in dict.fromkeys(r["scene"].split(":")[1] for r in profiled):
            parts = {r["scene"].split(":")[2]: r["wall_s"] for r in profiled if r["scene"].split(":")[1] == scene}
            lines.append(f"  {scene:18} " + "  ".join(
                f"{k} {v * 1e9:.1f}" if k.startswith("pair_ns") else f"{k} {v * 1e3:.3f}" for k, v in parts.items()))
    costs = [r for r in rows if r["scene"] in COST_ROWS]
    if costs:
        lines += ["", "what a step, a run and a stored frame cost besides their particle-steps (Numba; granval plan)"]
        for r in costs:
            lines.append(f"  {r['scene']:11} {r['particles']:6d} beads: {r['wall_s'] / r['steps'] * 1e3:.4g} ms "
                         f"{'a step' if r['scene'] == 'step-cost' else 'once' if r['scene'] == 'run-cost' else 'a frame'}")
    memory = {(r["scene"], r["engine"]): r for r in rows if r["scene"] in MEMORY_ROWS}
    if memory:
        lines += ["", "memory per particle, B (the growth of the engine's own process's peak resident memory from "
                      "a fifth of ten beds to all ten, one box, per particle added; 1 worker)"]
        for engine in dict.fromkeys(e for _, e in memory):
            s, h = memory.get(("memory-static", engine)), memory.get(("memory-history", engine))
            ratio = (f"{h['bytes_per_particle'] / s['bytes_per_particle']:.2f}"
                     if s and h and s["bytes_per_particle"] > 0 and h["bytes_per_particle"] > 0 else "-")
            lines.append(f"  {engine:9} static {s['bytes_per_particle'] if s else math.nan:7.0f}  history "
                         f"{h['bytes_per_particle'] if h else math.nan:7.0f}  history/static {ratio}")
    for r in rows:
        if r["scene"].startswith("compile"):
            lines.append(f"{r['scene']}: start-up {r['wall_s']:.2f} s ({r['note']})")
    return "\n".join(lines)
