"""What a preset's pipeline has done and what is left (`granval matrix left`): each run and bed of the run matrix,
its state on disk, and the particle-steps and hours its rest takes at `granval plan`'s rates (studies/cost.py).

A run is `done` when RUN.h5 opens as a complete run (granval/trajectory.py's reader: every element there, the
`complete` mark a writer sets on closing), `partial` when it can resume: a Numba checkpoint (RUN.h5.checkpoint,
its step read from the archive's `meta` member alone) or an external engine's restart file (RUN.h5.ENGINE/:
restart.<step> and granval-resume.json, granval/external.py), `not started` otherwise. A bed (the matrix's
`<case>.r<K>.settled.h5`) is `done` when it reads back whole (protocol/bed.py: its arrays and SHA-256); the
settling keeps no checkpoint, and what is left of it is its [settle] cap, an upper bound. A run `granval run`
would refuse (its scene has no such preset, its dt is above the stability limit) is `cannot run`, with the reason,
and left out of the totals. Nothing is written and no claim is taken: a lock file is only seen, so that a running
pipeline is never disturbed.
"""
from __future__ import annotations

import csv
import dataclasses
import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from granval.matrix import Bed, Expansion, Run
from granval.scene import Scene, SceneError, load_scene
from granval.studies.cost import Stage, bench_rows, estimate, stages

STATUSES = ("done", "partial", "not started", "cannot run")
COLUMNS = ("run", "study", "engine", "status", "steps_done", "steps_total", "particle_steps_left", "hours_left",
           "rate_label")
# a tag's option words (granval/matrix.py's Tag.options, `granval run`'s options) as with_model's keywords
MODEL_OPTIONS = {"--friction": ("friction", float), "--restitution": ("restitution", float),
                 "--stiffness": ("stiffness", float), "--steps-per-collision": ("steps_per_collision", float),
                 "--duration": ("duration", float), "--variant": ("variant", str),
                 "--integrator": ("integrator", str)}
# the studies of matrix.toml in the order Expansion adds their runs (a run two studies share is the first's)
STUDIES = ("appendix_a", "rose_tanaka", "curtain", "kn_study", "soft", "softening")


@dataclass(frozen=True)
class Left:
    """One run's or bed's row: where it stands and what its rest costs."""
    run: str                  # its name under the runs folder, without .h5
    study: str
    engine: str
    status: str               # STATUSES
    steps_done: int
    steps_total: int
    particle_steps_left: int
    seconds_left: float       # wall seconds of the rest on its workers
    workers: int              # threads (numba) or MPI ranks
    rate_label: str           # plan's: the bench row used, or the NOMINAL rate
    note: str = ""
    bed: bool = False         # a settling: steps and time at most (the [settle] cap)

    @property
    def hours_left(self) -> float:
        return self.seconds_left / 3600.0

    @property
    def core_hours_left(self) -> float:
        return self.seconds_left * self.workers / 3600.0


def studies_of(x: Expansion) -> dict[str, str]:
    """Run path (under runs/, no suffix) -> the matrix study that lists it first."""
    lists = dict(appendix_a=x.stats, rose_tanaka=x.angle_stats, curtain=x.curtain_stats, kn_study=x.kn_stats,
                 soft=([x.soft_reference] if x.soft_reference else []) + (x.soft_exits or []),
                 softening=x.softening_stats)
    found: dict[str, str] = {}
    for study in STUDIES:
        for name in lists[study]:
            for suffix in (".stats.json", ".curtain.json", ".exit.json"):
                name = name.removesuffix(suffix)
            found.setdefault(name, study)
    return found


def bed_scene(bed: Bed, scenes: Path | None = None) -> Scene:
    """The scene a bed settles from, as `granval settle` builds it: preset, replica, depth, angle."""
    from granval.overrides import with_angle, with_depth, with_replica
    from granval.scenes import scene_path
    path = Path(scenes) / f"{bed.case.scene}.toml" if scenes else scene_path(f"{bed.case.scene}.toml")
    return with_angle(with_depth(with_replica(load_scene(path, bed.preset), bed.replica), bed.case.depth),
                      bed.case.angle)


def run_scene(run: Run, base: Scene) -> Scene:
    """The scene a run steps, as `granval run` builds it: the bed's scene opened (`with_bed`: no [settle] stage
    left, the bed settled with the scene's own model; its own particles stand for the bed's, the same beads) with
    the tag's model."""
    from granval.overrides import with_bed, with_model
    words, model = list(run.tag.options), {}
    for option, value in zip(words[::2], words[1::2]):
        keyword, kind = MODEL_OPTIONS[option]
        model[keyword] = kind(value)
    p = base.particles
    opened = with_bed(base, dict(position=p.position, velocity=p.velocity, angular_velocity=p.angular_velocity,
                                 radius=p.radius, fixed=p.fixed))
    return with_model(opened, tangential=run.tag.tangential, **model)


def run_file(runs_dir: Path, preset: str, path: str) -> Path:
    """Where the matrix's `path` (<preset>/<name>) lies: in `runs_dir` for the preset's own runs, in its sibling
    folder for a run another preset's folder holds (a soft study's runs_in)."""
    folder, name = path.split("/", 1)
    return (Path(runs_dir) if folder == preset else Path(runs_dir).parent / folder) / name


def checkpoint_meta(path: Path) -> dict:
    """A Numba checkpoint's meta (solver/checkpoint.py: step, frames, dt, particles, ...), its `meta` member alone
    read from the archive; ValueError when that cannot be read."""
    try:
        with np.load(path, allow_pickle=False) as data:
            meta = json.loads(str(data["meta"]))
    except Exception as err:  # noqa: BLE001 (zipfile.BadZipFile, KeyError, ValueError, OSError, ...)
        raise ValueError(f"{type(err).__name__}: {err}") from None
    if not isinstance(meta, dict) or not isinstance(meta.get("step"), int):
        raise ValueError("its meta holds no step")
    return meta


def run_progress(out: Path, engine: str, scene: Scene) -> tuple[str, int, str]:
    """(status, steps done, note) of the run that writes `out` in `engine`, from the files beside it."""
    from granval.claim import lock_path
    from granval.external import RESUME_FILE, latest_restart, restart_folder
    from granval.physics import time_step
    from granval.solver import checkpoint as ckpt
    from granval.trajectory import trajectory_frames
    ts = time_step(scene)
    notes = []
    try:
        frames = trajectory_frames(out)
        if frames != ts.frames + 1:
            notes.append(f"it holds {frames} frames, the matrix's run {ts.frames + 1}")
        return "done", ts.total_steps, "; ".join(notes)
    except FileNotFoundError:
        pass
    except ValueError as err:
        notes.append(str(err).replace(str(out), out.name))
    if lock_path(out).exists():              # only seen: its holder is never asked (no flock on it)
        notes.append("a lock file is there: a process may be running it")
    if engine == "numba":
        if ckpt.failed_path(out).exists():
            notes.append(f"{ckpt.failed_path(out).name} keeps a run its guard stopped")
        path = ckpt.checkpoint_path(out)
        if path.exists():
            try:
                meta = checkpoint_meta(path)
            except ValueError as err:
                return "not started", 0, "; ".join(notes + [f"{path.name} is unreadable ({err}): the run starts over"])
            mine = dict(particles=scene.particles.count, dt=ts.dt, steps_per_frame=ts.steps_per_frame)
            other = [k for k, v in mine.items() if meta.get(k) != v]
            if other:
                return "not started", 0, "; ".join(notes + [f"{path.name} is another run's ({', '.join(other)} "
                                                            "differ): the run starts over"])
            return "partial", min(int(meta["step"]), ts.total_steps), "; ".join(notes)
        if ckpt.frames_path(out).exists():
            notes.append(f"{ckpt.frames_path(out).name} without a checkpoint: the run starts over")
        return "not started", 0, "; ".join(notes)
    folder = restart_folder(out, engine)
    if folder.is_dir():
        step = latest_restart(folder)
        try:
            held = json.loads((folder / RESUME_FILE).read_text())
        except (OSError, ValueError):
            held = None
        if step is None:
            notes.append(f"{folder.name}/ holds no restart file yet: the run starts over")
        elif not isinstance(held, dict) or held.get("steps") != ts.total_steps or held.get("dt") != ts.dt:
            notes.append(f"{folder.name}/ holds another run's restart files (its {RESUME_FILE} differs): the run "
                         "starts over")
        else:
            return "partial", min(step, ts.total_steps), "; ".join(notes)
    return "not started", 0, "; ".join(notes)


def bed_progress(path: Path) -> tuple[str, str]:
    """(status, note) of a settled bed: done when it reads back whole (protocol/bed.py's load_state)."""
    from granval.integrity import DamagedFile
    from granval.protocol.bed import load_state
    if not path.exists():
        return "not started", ""
    try:
        load_state(path)
    except DamagedFile as err:
        return "not started", f"{' '.join(str(err).replace(str(path), path.name).split())}: it settles again"
    return "done", ""


def _row(name, study, stage: Stage, status, steps_done, note, rows, where, bed=False) -> Left:
    """The row of `stage` with `steps_done` of its steps behind it: what is left priced as plan prices a stage."""
    est = estimate(stage, rows, where)
    steps_left = max(0, stage.steps - steps_done)
    frames_left = round(stage.frames * steps_left / stage.steps) if stage.steps else 0
    rest = dataclasses.replace(stage, steps=steps_left, frames=frames_left)
    seconds = est.seconds(rest) if steps_left else 0.0
    return Left(name, study, stage.engine, status, steps_done, stage.steps, rest.particle_steps, seconds,
                stage.workers, est.source, note, bed)


def left(x: Expansion, runs_dir: Path, *, bench: Path | None = None, threads: int = 1, ranks: int = 1,
         scenes: Path | None = None) -> list[Left]:
    """Every bed and run of the expansion (each bed before its first run), where it stands in `runs_dir` (the
    preset's folder) and what is left of it, at plan's rates for `threads` Numba threads and `ranks` MPI ranks
    (the pipeline's defaults: one each). SceneError when no scene of the matrix has the preset, or `runs_dir` is
    no folder."""
    rows, where = bench_rows(bench)
    study = studies_of(x)
    bases: dict[Bed, Scene | SceneError] = {}
    for run in x.runs.values():
        if run.bed not in bases:
            try:
                bases[run.bed] = bed_scene(run.bed, scenes)
            except SceneError as err:
                bases[run.bed] = err
    if bases and all(isinstance(b, SceneError) for b in bases.values()):
        raise next(iter(bases.values()))
    if not Path(runs_dir).is_dir():
        raise SceneError(f"--runs-dir {runs_dir}: no such folder (the preset's runs folder, runs/{x.preset} by "
                         "default)")
    out, beds_done = [], set()
    for path, run in x.runs.items():
        base, runs_study = bases[run.bed], study.get(path, "other")
        if run.bed not in beds_done:
            beds_done.add(run.bed)
            bed_name = run.bed.name.removesuffix(".h5")
            if isinstance(base, SceneError):
                out.append(_cannot(bed_name, runs_study, "numba", base, bed=True))
            else:
                settle = [s for s in stages(base, "numba", threads) if s.name == "settle"]
                if settle:
                    status, note = bed_progress(run_file(runs_dir, x.preset, f"{run.preset}/{run.bed.name}"))
                    steps_done = settle[0].steps if status == "done" else 0
                    out.append(_row(bed_name, runs_study, settle[0], status, steps_done, note, rows, where, True))
        if isinstance(base, SceneError):
            out.append(_cannot(run.name, runs_study, run.tag.engine, base))
            continue
        try:
            scene = run_scene(run, base)
            stage = stages(scene, run.tag.engine, threads, ranks)[-1]
        except SceneError as err:
            out.append(_cannot(run.name, runs_study, run.tag.engine, err))
            continue
        status, steps_done, note = run_progress(run_file(runs_dir, x.preset, path + ".h5"), run.tag.engine, scene)
        out.append(_row(run.name, runs_study, stage, status, steps_done, note, rows, where))
    return out


def _cannot(name: str, study: str, engine: str, err: SceneError, bed: bool = False) -> Left:
    reason = " ".join(str(err).split())
    return Left(name, study, engine, "cannot run", 0, 0, 0, 0.0, 1, "", reason, bed)


def totals(table: list[Left], cores: int) -> list[tuple[str, dict]]:
    """Per study (in the table's order), then "all": its runs and its beds by status (`runs`, `beds`: status ->
    count), the particle-steps and core-hours left (beds at their cap) and the wall hours on `cores` cores (at
    best: the core-hours spread over them, and never less than the longest run left)."""
    groups: dict[str, list[Left]] = {}
    for row in table:
        groups.setdefault(row.study, []).append(row)
    groups["all"] = table
    out = []
    for name, rows in groups.items():
        core_h = sum(r.core_hours_left for r in rows)
        longest = max((r.hours_left for r in rows), default=0.0)
        out.append((name, dict(runs={s: sum(r.status == s for r in rows if not r.bed) for s in STATUSES},
                               beds={s: sum(r.status == s for r in rows if r.bed) for s in STATUSES},
                               particle_steps_left=sum(r.particle_steps_left for r in rows),
                               core_hours_left=core_h, wall_hours_left=max(core_h / max(1, cores), longest),
                               capped=any(r.bed and r.status in ("partial", "not started") for r in rows))))
    return out


def _counted(count: dict, what: str) -> str:
    return f"{what} " + ", ".join(f"{n} {s}" for s, n in count.items() if n or s != "cannot run")


def lines(table: list[Left], cores: int) -> list[str]:
    """The table as `granval matrix left` prints it: one line per run, the rates' labels once, the totals."""
    labels = list(dict.fromkeys(r.rate_label for r in table if r.rate_label))
    width = max((len(r.run) for r in table), default=10)
    out = []
    for r in table:
        cap = "<=" if r.bed and r.status != "cannot run" else ""
        rate = f"[{labels.index(r.rate_label) + 1}]" if r.rate_label else ""
        steps = f"{r.steps_done}/{r.steps_total}" if r.status != "cannot run" else "-"
        out.append(f"{r.run:<{width}}  {r.study:<11} {r.engine:<8} {r.status:<11} {steps:>15}  "
                   f"{cap}{r.particle_steps_left:.3e} particle-steps  {cap}{r.hours_left:.2f} h {rate}"
                   + (f"  ({r.note})" if r.note else ""))
    out += [f"[{k + 1}] {label}" for k, label in enumerate(labels)]
    for name, t in totals(table, cores):
        cap = " (beds at their [settle] cap: at most)" if t["capped"] else ""
        out.append(f"{'total' if name == 'all' else name}: {_counted(t['runs'], 'runs')}; "
                   f"{_counted(t['beds'], 'beds')}; left {t['particle_steps_left']:.3e} particle-steps, "
                   f"{t['core_hours_left']:.2f} core-hours, {t['wall_hours_left']:.2f} h on {cores} cores at "
                   f"best{cap}")
    return out


def write_csv(table: list[Left], path: Path):
    """The table as CSV (COLUMNS), written whole or not at all."""
    from granval.integrity import written_whole
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with written_whole(path) as partial, open(partial, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(COLUMNS)
        for r in table:
            writer.writerow([r.run, r.study, r.engine, r.status, r.steps_done, r.steps_total, r.particle_steps_left,
                             f"{r.hours_left:.6g}", r.rate_label])


def machine_cores() -> int:
    """The cores this process may run on (make -j's share of the machine)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:   # not Linux
        return os.cpu_count() or 1
