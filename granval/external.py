"""An external engine's run (LIGGGHTS, LAMMPS): segments with restart files, resume, dumps to the trajectory writer.

`run_external(engine, scene, out, ...)` renders the scene, runs the engine's binary on the deck (under the MPI
launcher for K > 1 ranks), and converts its `dump custom` parts into `granval.trajectory.TrajectoryWriter`.
`Engine` holds what differs between the engines: names, error class, binary, launcher, version line, attributes.
"""
from __future__ import annotations

import json
import math
import os
import re
import shlex
import shutil
import signal
import subprocess
import tempfile
import time as wallclock
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from granval.effects import effects_of
from granval.integrity import DamagedFileWarning, check_room
from granval.physics import INERTIA_FACTOR, particle_masses, time_step
from granval.scene import Scene, scene_hash
from granval.trajectory import OBSERVABLES, TrajectoryWriter

COLUMNS = ("id", "x", "y", "z", "ix", "iy", "iz", "vx", "vy", "vz", "omegax", "omegay", "omegaz")
DUMP_FILE = "frames.dump"
RESUME_FILE = "granval-resume.json"
NOMINAL_RATE = 5e6   # particle-steps/s per rank: turns --checkpoint-seconds into a fixed number of frames


@dataclass(frozen=True)
class Engine:
    name: str                                      # "LIGGGHTS": how messages name it
    key: str                                       # "liggghts": RUN.h5.KEY/, log.KEY, attributes engine, KEY_*
    error: type                                    # its error class (a SceneError)
    find_binary: Callable[[], str]
    launcher_command: Callable[[int, str | None], list[str]]
    version: Callable[[str], str]                  # the version an output line states, else ""
    own_attrs: Callable[[object], dict]            # the run's engine-specific attributes, from the rendered deck


def restart_folder(out, key: str) -> Path:
    """Where a resumable run keeps its deck, restart files and dump parts: RUN.h5.KEY/."""
    out = Path(out)
    return out.with_name(out.name + "." + key)


def segment_frames(scene: Scene, ranks: int, checkpoint_frames: int | None, checkpoint_seconds: float | None) -> int:
    """Frames between restart files: --checkpoint-frames K, else what the engine runs in about T seconds at a
    nominal 5 M particle-steps/s per rank (a fixed number: an interrupted and an uninterrupted run must cut
    their segments at the same steps), 0 without either (one segment, no restart files)."""
    ts = time_step(scene)
    if checkpoint_frames:
        return int(checkpoint_frames)
    if checkpoint_seconds:
        per_frame = scene.particles.count * ts.steps_per_frame / (NOMINAL_RATE * ranks)
        return max(1, round(checkpoint_seconds / per_frame))
    return 0


def latest_restart(folder: Path) -> int | None:
    steps = [int(p.name.split(".", 1)[1]) for p in folder.glob("restart.*") if p.name.split(".", 1)[1].isdigit()]
    return max(steps) if steps else None


def launcher_words(error: type, ranks: int, template: str | None, setting: str, default: str, examples: str,
                   fields: Callable[[], dict], hint: Callable[[str], str]) -> list[str]:
    """The words that start `ranks` MPI ranks: `template` (--launcher), else $`setting`, else `default`, with
    {ranks} and `fields()` filled in; `error` (one line naming the setting) for a template without {ranks}, with
    other fields or unbalanced quotes, or whose program is not found (`hint(program)` says how to install it)."""
    if template is not None:
        where, text = "--launcher", template
    elif os.environ.get(setting):
        where, text = setting, os.environ[setting]
    else:
        where, text = "the default launcher", default

    def bad(why):
        return error(f"{where} = {text!r}: {why}; give the command that starts MPI ranks with {{ranks}} "
                     f"where their number goes, {examples}")
    try:
        words = shlex.split(text)
    except ValueError as err:
        raise bad(f"cannot be split into words ({err})") from None
    if not any("{ranks}" in w for w in words):
        raise bad("has no {ranks}")
    try:
        words = [w.format(ranks=ranks, **fields()) for w in words]
    except (KeyError, IndexError, ValueError) as err:
        raise bad(f"has a field other than {{ranks}} ({err})") from None
    program = shutil.which(words[0])
    if program is None:
        raise bad(f"its program {words[0]!r} is not found on PATH{hint(words[0])}")
    return [program] + words[1:]


def _command(engine: Engine, binary: str, deck: str, ranks: int, variables: dict | None = None,
             launcher: str | None = None) -> list[str]:
    cmd = [binary, "-in", deck, "-log", f"log.{engine.key}"]
    for name, value in (variables or {}).items():
        cmd += ["-var", name, str(value)]
    # The engine's stdout is block-buffered into our pipe, and an error on one rank (error->one(), e.g. "ERROR on
    # proc 0: assertion failed ...") calls MPI_Abort without flushing it: the ERROR line was lost and only the
    # MPI_ABORT banner came back. Line buffering (coreutils stdbuf) keeps it.
    stdbuf = shutil.which("stdbuf")
    if stdbuf is not None:
        cmd = [stdbuf, "-oL", "-eL"] + cmd
    if ranks > 1:
        cmd = engine.launcher_command(ranks, launcher) + cmd
    return cmd


def _error_text(lines: list[str]) -> str:
    """The ERROR line(s) the engine printed, else the last lines of its output."""
    errors = [line.strip() for line in lines if "ERROR" in line]
    if errors:
        return "\n".join(list(dict.fromkeys(errors))[:4])
    tail = [line.rstrip() for line in lines[-15:]]
    return "no ERROR line; the output ended with:\n" + "\n".join(tail)


def _die_with_parent():
    """In the child before exec (Linux): SIGKILL it when granval dies, even by SIGKILL, so no orphaned engine
    goes on writing into a restart folder that a rerun resumes from."""
    try:
        import ctypes
        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)   # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def _run_process(engine: Engine, cmd: list[str], folder: Path, total_steps: int,
                 progress: bool) -> tuple[list[str], str]:
    """Run the engine in `folder`, streaming its thermo lines into a progress bar; returns (output lines, version)."""
    bar = None
    if progress:  # (only for runs long enough to watch, as in the Numba engine)
        from tqdm import tqdm
        bar = tqdm(total=total_steps, unit="step", desc=engine.key, leave=False)
    lines: list[str] = []
    version = ""
    thermo = re.compile(r"^\s*(\d+)\s+\d+\s+\S+\s*$")  # "step atoms ke"
    done = 0
    proc = subprocess.Popen(cmd, cwd=folder, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, errors="replace", bufsize=1,
                            preexec_fn=_die_with_parent)
    try:
        for line in proc.stdout:
            lines.append(line)
            if not version:
                version = engine.version(line)
            m = thermo.match(line)
            if m and bar is not None:
                step = int(m.group(1))
                bar.update(max(0, step - done))
                done = max(done, step)
        rc = proc.wait()
    except BaseException:
        proc.kill()
        proc.wait()
        raise
    finally:
        if bar is not None:
            bar.close()
    if rc != 0 or not any(line.startswith("Loop time") for line in lines):
        raise engine.error(f"{engine.name} failed (exit status {rc}){_no_room(folder)}; its folder {folder} is "
                           f"kept for inspection (log.{engine.key}):\n{_error_text(lines)}")
    return lines, version


def _no_room(folder: Path) -> str:
    """Why writing may have failed: a file-size limit in force, or a disk nearly full (else nothing)."""
    import resource
    limit = resource.getrlimit(resource.RLIMIT_FSIZE)[0]
    if limit != resource.RLIM_INFINITY:
        return f" with a file-size limit of {limit} bytes in force (ulimit -f): its files may not have fit"
    if shutil.disk_usage(folder).free < 64e6:
        return " with the disk nearly full: its files may not have fit"
    return ""


def _loop_time(lines: list[str]) -> float:
    """The engine's own "Loop time of T on P procs", summed over the run's segments: the time stepping and dumps,
    without start-up."""
    return sum(float(line.split()[3]) for line in lines if line.startswith("Loop time of"))


def _rebuilds(lines: list[str]) -> int:
    """The engine's "Neighbor list builds = K" (the Numba engine's `rebuilds`)."""
    for line in reversed(lines):
        if line.startswith("Neighbor list builds"):
            return int(line.split("=")[1])
    return -1


def read_dump_frames(path: Path, n: int, stop: int | None = None, error: type = ValueError):
    """Yield (step, columns (n, 13) float array) per frame of a `dump custom` file sorted by id, up to (not
    including) step `stop`; `error` for a dump that is not the deck's."""
    with open(path) as f:
        while True:
            line = f.readline()
            if not line:
                return
            if not line.startswith("ITEM: TIMESTEP"):
                raise error(f"{path}: unexpected dump line {line!r}")
            step = int(f.readline())
            if stop is not None and step >= stop:
                return
            f.readline()
            count = int(f.readline())
            if count != n:
                raise error(f"{path}: step {step} has {count} atoms, the scene has {n} (atoms lost?)")
            for _ in range(4):  # BOX BOUNDS + 3 lines
                f.readline()
            header = f.readline().split()[2:]
            if tuple(header) != COLUMNS:
                raise error(f"{path}: dump columns {header} are not {COLUMNS}")
            text = "".join(f.readline() for _ in range(n))
            rows = np.array(text.split(), dtype=float).reshape(n, len(COLUMNS))
            yield step, rows[np.argsort(rows[:, 0], kind="stable")]


def wrap(x: np.ndarray, image: np.ndarray, lo: np.ndarray, hi: np.ndarray, periodic) -> tuple[np.ndarray, np.ndarray]:
    """Wrap coordinates into the periodic box, adjusting image counts (the engines wrap only at re-neighbouring)."""
    x, image = x.copy(), image.copy()
    for a in range(3):
        if not periodic[a]:
            continue
        length = hi[a] - lo[a]
        shift = np.floor((x[:, a] - lo[a]) / length)
        x[:, a] -= shift * length
        image[:, a] += shift.astype(np.int32)
        # floor() of a value just below 0 can leave x == hi after the shift
        edge = x[:, a] >= hi[a]
        x[edge, a] -= length
        image[edge, a] += 1
    return x, image


def run_external(engine: Engine, render: Callable, scene: Scene, out: Path, *, progress, scene_path, ranks,
                 keep_folder, checkpoint_frames, checkpoint_seconds, resume, say, attrs, launcher) -> dict:
    """Run `scene` in `engine` (its deck from `render`) and write an H5MD trajectory to `out`; returns run metadata.

    `keep_folder`: render and run there instead of a scratch folder, and keep it (for inspection). With a
    checkpoint cadence the run keeps restart files in RUN.h5.KEY/, and `resume` continues from the last.
    `attrs` are stored with the run's own attributes (the settled bed's facts). `run_seconds` is the engine's own
    loop time; `compile_seconds` is 0 (compiled ahead of time: its start-up is `setup_s`, the whole process
    `process_s`). `launcher`: the MPI launcher template for ranks > 1 (the engine's `launcher_command`).
    """
    if ranks < 1:
        raise engine.error(f"--np {ranks}: the number of MPI ranks must be >= 1")
    binary = engine.find_binary()
    if ranks > 1:
        engine.launcher_command(ranks, launcher)   # a bad launcher is refused before anything is rendered
    segments = segment_frames(scene, ranks, checkpoint_frames, checkpoint_seconds)
    if keep_folder is not None:
        folder = Path(keep_folder)
    elif segments:
        folder = restart_folder(out, engine.key)
    else:
        folder = Path(tempfile.mkdtemp(prefix=f"granval-{engine.key}-"))
    t0 = wallclock.perf_counter()
    ts = time_step(scene)
    held = dict(scene_sha256=scene_hash(scene), ranks=ranks, segment_frames=segments, dt=ts.dt,
                steps=ts.total_steps)
    start = _resume_point(engine, folder, held, say) if (resume and segments and keep_folder is None) else None
    if start is None and keep_folder is None and segments and folder.exists():
        shutil.rmtree(folder)
    rendered = render(scene, folder, segment_frames=segments or None, ranks=ranks)
    (folder / RESUME_FILE).write_text(json.dumps(held))
    t1 = wallclock.perf_counter()
    watch = progress and ts.total_steps * scene.particles.count > 2e7
    try:
        cmd = _command(engine, binary, rendered.deck, ranks, _segment_vars(rendered, start), launcher)
        lines, version = _run_process(engine, cmd, folder, rendered.steps, watch)
    except engine.error as err:
        if start is None:
            raise
        # a restart file the engine cannot read (damaged) is never fatal: the run starts over
        warnings.warn(f"resuming from {folder / f'restart.{start}'} failed ({str(err).splitlines()[-1]}); the run "
                      "starts over", DamagedFileWarning, stacklevel=3)
        for part in folder.glob("frames.*.dump"):
            part.unlink()
        start = None
        cmd = _command(engine, binary, rendered.deck, ranks, _segment_vars(rendered, None), launcher)
        lines, version = _run_process(engine, cmd, folder, rendered.steps, watch)
    except KeyboardInterrupt:
        if segments and latest_restart(folder) is not None:
            raise KeyboardInterrupt(f"{engine.name} stopped; its restart files are kept in {folder}: run the same "
                                    "command again to resume (--fresh starts over)") from None
        raise
    process_s = wallclock.perf_counter() - t1
    run_s = _loop_time(lines) or process_s

    p = scene.particles
    mass = particle_masses(scene)
    free = ~p.fixed
    inertia = INERTIA_FACTOR * mass * p.radius ** 2
    box_lo = scene.box.lo if scene.box is not None else np.zeros(3)
    box_hi = scene.box.hi if scene.box is not None else np.zeros(3)
    periodic = scene.box.periodic if scene.box is not None else (False, False, False)
    processors = f"{engine.key}_processors"
    attrs = dict(scene=scene.text, scene_path=scene_path, preset=scene.preset or "", engine=engine.key,
                 engine_version=version,
                 variant=scene.contact.variant, tangential=scene.contact.tangential,
                 integrator=scene.time.integrator, dt=ts.dt, collision_time=ts.collision_time,
                 steps_per_collision=scene.time.steps_per_collision, effects="; ".join(effects_of(scene).describe()),
                 **engine.own_attrs(rendered), ranks=ranks,
                 **{processors: " ".join(str(n) for n in rendered.processors)},
                 model_differences="; ".join(rendered.model_differences) or "none", **(attrs or {}))
    check_room(out, 1.1 * (ts.frames + 1) * p.count * (3 * 3 * 8 + 4 * 3 + 16) + 1e6)
    writer = TrajectoryWriter(out, radius=p.radius, mass=mass, fixed=p.fixed, box_lo=box_lo, box_hi=box_hi,
                              periodic=periodic, attrs=attrs, observables=OBSERVABLES)
    try:
        frames = 0
        expected = 0
        for step, rows in read_dump_parts(folder, p.count, engine.error):
            if step != expected:
                raise engine.error(f"dump frame at step {step}, expected step {expected}")
            x, image = wrap(rows[:, 1:4], rows[:, 4:7].astype(np.int32), box_lo, box_hi, periodic)
            v, w = rows[:, 7:10], rows[:, 10:13]
            # what the engine gives of the energy budget: its kinetic energy, translational + rotational, and the
            # heights; its contact springs and dashpots are not in the dump (NaN, the same layout as Numba's)
            rotational = 0.5 * float(np.sum(inertia[free] * np.sum(w[free] ** 2, axis=1)))
            ke = 0.5 * float(np.sum(mass[free] * np.sum(v[free] ** 2, axis=1))) + rotational
            unwrapped = x[free] + image[free] * (box_hi - box_lo) * np.asarray(periodic, float)
            gravitational = -float(np.sum(mass[free] * (unwrapped @ scene.gravity)))
            writer.append(step, step * ts.dt, position=x, image=image, velocity=v, angular_velocity=w,
                          kinetic_energy=ke, rotational_energy=rotational, gravitational_energy=gravitational,
                          elastic_energy=math.nan, dissipated_energy=math.nan)
            frames += 1
            expected += rendered.steps_per_frame
        if frames != ts.frames + 1:
            raise engine.error(f"the dump has {frames} frames, expected {ts.frames + 1}")
        stepped = ts.total_steps - (start or 0)   # a resumed run's process stepped from its restart on
        meta = dict(run_seconds=run_s, compile_seconds=0.0, wall_s=run_s, process_s=process_s, setup_s=t1 - t0,
                    steps=ts.total_steps, frames=frames, rebuilds=_rebuilds(lines),
                    particle_steps_per_s=stepped * p.count / max(run_s, 1e-12))
        writer.set_attrs(**meta)
        writer.close()
    except BaseException:
        writer.abort()
        raise
    meta["resumed_from_step"] = start or 0
    meta["processors"] = attrs[processors]
    if keep_folder is None:
        shutil.rmtree(folder, ignore_errors=True)
    return meta


def _resume_point(engine: Engine, folder: Path, held: dict, say) -> int | None:
    """The step of the last restart file in `folder` if it holds this very run (scene, ranks, cadence), else
    None (said why)."""
    if not folder.exists():
        return None
    try:
        found = json.loads((folder / RESUME_FILE).read_text())
    except (OSError, ValueError):
        found = None
    if found != held:
        what = "the scene changed" if isinstance(found, dict) and found.get("scene_sha256") != \
            held["scene_sha256"] else "the ranks or the cadence differ" if isinstance(found, dict) else \
            "it does not say which run it holds"
        say(f"{engine.name} restart folder {folder} does not match this run ({what}); starting over")
        return None
    start = latest_restart(folder)
    if start is None:
        say(f"no {engine.name} restart file in {folder} yet; starting over")
        return None
    say(f"resuming the {engine.name} run from {folder / f'restart.{start}'} (step {start} of {held['steps']})")
    return start


def _segment_vars(rendered, start: int | None) -> dict:
    """-var overrides of explicit.in: the dump part's name and, resuming, the restart and the next segment."""
    if start is None:
        return dict(dump_file="frames.0.dump")
    return dict(dump_file=f"frames.{start}.dump", resume=1, restart_file=f"restart.{start}",
                first_segment=start // rendered.segment_steps + 1)


def read_dump_parts(folder: Path, n: int, error: type = ValueError):
    """The frames of the dump parts frames.START.dump in order: each part up to the next one's start (a part
    cut off by a kill ends after that restart step, so its whole frames are the ones used)."""
    parts = sorted((int(p.name.split(".")[1]), p) for p in folder.glob("frames.*.dump")
                   if p.name.split(".")[1].isdigit())
    if not parts:   # a folder rendered and run by hand
        yield from read_dump_frames(folder / DUMP_FILE, n, error=error)
        return
    for k, (first, path) in enumerate(parts):
        end = parts[k + 1][0] if k + 1 < len(parts) else None
        for step, rows in read_dump_frames(path, n, stop=end, error=error):
            if step >= first:
                yield step, rows


def deck_domain(scene: Scene) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """A deck's box bounds and boundary styles: periodic axes from [box]; others shrink-wrapped ('m') around
    everything (particles, planes' points, segments' corners) with a margin of 4 R_max."""
    p = scene.particles
    pts = [p.position - p.radius[:, None], p.position + p.radius[:, None]]
    pts += [pl.point[None, :] for pl in scene.planes]
    for s in scene.segments:
        pts.append(np.array([s.corner, s.corner + s.edge1, s.corner + s.edge2, s.corner + s.edge1 + s.edge2]))
    if scene.box is not None:
        pts += [scene.box.lo[None, :], scene.box.hi[None, :]]
    pts = np.concatenate(pts)
    margin = 4.0 * float(p.radius.max())
    lo, hi = pts.min(axis=0) - margin, pts.max(axis=0) + margin
    styles = ["m", "m", "m"]
    if scene.box is not None:
        for a in range(3):
            if scene.box.periodic[a]:
                lo[a], hi[a], styles[a] = scene.box.lo[a], scene.box.hi[a], "p"
    return lo, hi, styles
