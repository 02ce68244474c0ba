"""What a run will cost before it runs (`granval plan`): its particle-steps and its time on this machine.

A run is its stages: the settling of the bed (Section 2.4, always in the Numba engine; it stops once the bed is at
rest, so its steps are an upper bound, the [settle] cap) and the run itself in the chosen engine. Each stage takes
particles x steps particle-steps, the steps being those the engine takes: `time_step` (dt = tau/N lowered to fit
the output interval) of the scene as it settles (`settling_scene`) and as it runs. A run with a [sink] is priced with
every bead for every step: the beads it removes cost nothing from then on, so its price is an upper bound (the run
records the free beads' particle-steps it took, `sink_free_particle_steps`).

Its time is particle-steps / rate, the rate measured by `granval bench` (a bench CSV, the columns of `bench`) in
the row of the same engine and worker count (threads or ranks) whose scene is closest: the settling bed is a bed at
rest (`bed-<tangential>`), the run a discharging channel (`channel-<tangential>`), the tangential model being
static, history or frictionless (mu = 0); failing that the same kind with another tangential model, then the other
kind. Without a row of that worker count the nearest measured count is scaled linearly (ideal scaling: the time is
then a lower bound). Without a bench CSV, or without a row of the engine (numba, liggghts, lammps: LAMMPS' MPI
ranks, not its `lammps-omp` threads), the rate is the nominal 5 M particle-steps/s per worker that the external
engines' checkpoint cadence assumes (granval/external.py), labelled as such.

A step and a stored frame cost more than their particle-steps: each step has a fixed cost (the loop, the guards,
the list's checks: what a 4-bead run is made of) and each frame its energies, its record and its share of the
H5MD. The bench measures both (`step-cost`: seconds per step; `frame-cost`: seconds per frame at its bead count,
linear in the count between its rows) and the time adds them: particle-steps / rate + steps x step cost + frames x
frame cost. Without those rows the DEFAULT_STEP_S and DEFAULT_FRAME_S below are used, and said so.
"""
from __future__ import annotations

import csv
import re
from dataclasses import dataclass
from pathlib import Path

from granval.scene import Scene, SceneError

DEFAULT_BENCH = Path("reports/build/bench.csv")
BENCH_KIND = re.compile(r"^(bed|channel)-(static|history|frictionless)$")
COST_KIND = ("step-cost", "run-cost", "frame-cost")
# without a bench's step-cost and frame-cost rows: one core of a 2-core machine, the Numba engine (granval bench)
DEFAULT_STEP_S = 3.0e-5              # seconds per step of a 4-bead run
DEFAULT_RUN_S = 0.3                  # seconds a run costs once (its files)
DEFAULT_FRAME_S = (2.0e-3, 5.0e-5)   # seconds per stored frame: fixed, and per bead
NEEDED = ("scene", "engine", "workers", "particle_steps_per_s")


@dataclass(frozen=True)
class Stage:
    name: str          # "settle" or "run"
    engine: str        # "numba", "liggghts" or "lammps"
    workers: int       # threads (numba) or MPI ranks (liggghts, lammps)
    particles: int
    steps: int         # what the engine steps (settle: at most, the cap)
    kind: str          # the bench scene it resembles: bed-static, channel-history, ...
    frames: int = 0    # frames stored (settle: none, it keeps the bed only)
    note: str = ""     # what plan says of it besides (a bed cut from another scene's: where from)
    at_most: bool = False   # particles an upper bound (a cut not made yet)
    sink: bool = False      # a [sink] removes beads as they fall: every bead priced for every step, at most

    @property
    def particle_steps(self) -> int:
        return self.particles * self.steps


@dataclass(frozen=True)
class Estimate:
    rate: float        # particle-steps per second
    source: str        # which bench row, or the nominal rate, and how it was used
    step_s: float = 0.0                 # fixed seconds per step
    frame_s: tuple = (0.0, 0.0)         # seconds per stored frame: fixed, per bead
    costs: str = ""                     # where step_s, run_s and frame_s come from
    run_s: float = 0.0                  # seconds a run costs once (its files), with frames only

    def seconds(self, stage: Stage) -> float:
        return (stage.particle_steps / self.rate + stage.steps * self.step_s + (self.run_s if stage.frames else 0.0)
                + stage.frames * (self.frame_s[0] + self.frame_s[1] * stage.particles))


def _tangential(scene: Scene) -> str:
    from granval.effects import effects_of
    # "staticcap" does the static law's work per contact (the LIGGGHTS form of it): the static rows' rate
    return {0: "frictionless", 1: "static", 2: "history", 3: "static"}[effects_of(scene).tangential]


def stages(scene: Scene, engine: str = "numba", threads: int = 1, ranks: int = 1,
           states: Path | None = None) -> list[Stage]:
    """The settling (when the scene has a [settle] stage) and the run, with the steps their engine takes. A bed
    cut from another scene's (`protocol.cut`): that scene's settling where its bed is not in `states` yet, then the
    settling of the cut, on the beads it keeps (counted from that bed where it is there, else at most all of its
    free beads)."""
    from granval.overrides import settling_scene
    from granval.physics import time_step
    out, count, at_most = [], scene.particles.count, False
    if scene.settle is not None and scene.settle.cut_from is not None:
        out, count, at_most = _cut_stages(scene, threads, states)
    elif scene.settle is not None:
        bed = settling_scene(scene)
        out.append(Stage("settle", "numba", threads, bed.particles.count, time_step(bed).total_steps,
                         f"bed-{_tangential(bed)}"))
    ts = time_step(scene)
    out.append(Stage("run", engine, threads if engine == "numba" else ranks, count,
                     ts.total_steps, f"channel-{_tangential(scene)}", ts.frames + 1, at_most=at_most,
                     sink=scene.sink is not None))
    return out


def _cut_stages(scene: Scene, threads: int, states: Path | None) -> tuple[list[Stage], int, bool]:
    """(stages, beads of the cut bed, whether that count is an upper bound) of a bed cut from another scene's."""
    import numpy as np

    from granval.integrity import DamagedFile
    from granval.overrides import settling_scene
    from granval.physics import time_step
    from granval.protocol.bed import check_bed, settled_state_path
    from granval.protocol.cut import kept as kept_beads
    from granval.protocol.cut import parent_of
    s, parent = scene.settle, parent_of(scene)
    own = int(scene.particles.fixed.sum())
    where = f"{s.cut_from} (preset {s.cut_preset or 'base'})"
    path = settled_state_path(parent, Path(states or "states"))
    out, state = [], None
    if path.exists():
        try:
            state = check_bed(parent, path)
        except DamagedFile:
            state = None
    if state is None:
        bed = settling_scene(parent)
        out.append(Stage(f"settle {where}", "numba", threads, bed.particles.count, time_step(bed).total_steps,
                         f"bed-{_tangential(bed)}", note=f"its bed is not in {path.parent} yet: settled first"))
        kept, at_most, said = int((~parent.particles.fixed).sum()), True, "at most its free beads"
    else:
        kept = int(kept_beads(state, s.cut_below_y).sum())
        at_most, said = False, f"{kept} of its {int(np.sum(~state['fixed']))} free beads, from {path}"
    bed = settling_scene(scene)
    out.append(Stage("settle", "numba", threads, kept + own, time_step(bed).total_steps,
                     f"bed-{_tangential(bed)}", note=f"the bed of {where} cut at y = {s.cut_below_y:g} m: {said}",
                     at_most=at_most))
    return out, kept + own, at_most


def read_bench(path: Path) -> list[dict]:
    """The throughput rows of a bench CSV (bed-* and channel-* scenes); SceneError naming the file if it is not one."""
    path = Path(path)
    try:
        with open(path, newline="") as f:
            reader = csv.DictReader(f)
            missing = [c for c in NEEDED if c not in (reader.fieldnames or [])]
            if missing:
                raise SceneError(f"--bench {path}: not a bench CSV of granval bench: it has no column {missing[0]!r}")
            rows = []
            for k, row in enumerate(reader, start=2):
                if not BENCH_KIND.match(row["scene"] or "") and row["scene"] not in COST_KIND:
                    continue
                try:
                    row = dict(row, workers=int(row["workers"]), rate=float(row["particle_steps_per_s"]))
                except ValueError:
                    raise SceneError(f"--bench {path}, line {k}: workers {row['workers']!r} and "
                                     f"particle_steps_per_s {row['particle_steps_per_s']!r} must be numbers") from None
                if not row["rate"] > 0 or row["workers"] < 1:
                    raise SceneError(f"--bench {path}, line {k}: particle_steps_per_s must be > 0 and workers >= 1")
                if row["scene"] in COST_KIND:
                    try:
                        row.update(particles=int(row["particles"]), steps=int(row["steps"]),
                                   wall_s=float(row["wall_s"]))
                    except (KeyError, TypeError, ValueError):
                        raise SceneError(f"--bench {path}, line {k}: a {row['scene']} row needs numbers in "
                                         "particles, steps and wall_s") from None
                    if row["steps"] < 1 or not row["wall_s"] >= 0:
                        raise SceneError(f"--bench {path}, line {k}: steps must be >= 1 and wall_s >= 0")
                rows.append(row)
    except (OSError, UnicodeDecodeError) as err:
        raise SceneError(f"--bench {path}: cannot be read ({getattr(err, 'strerror', None) or err})") from None
    return rows


def estimate(stage: Stage, rows: list[dict] | None, where: str = "") -> Estimate:
    """The rate for `stage` from the bench rows (see the module's rule), or the nominal rate without rows."""
    rate = _rate(stage, [r for r in rows or () if r["scene"] not in COST_KIND], rows is not None, where)
    step_s, run_s, frame_s, costs = fixed_costs(stage, rows, where)
    return Estimate(rate.rate, rate.source, step_s, frame_s, costs, run_s)


def fixed_costs(stage: Stage, rows: list[dict] | None, where: str = "") -> tuple[float, float, tuple, str]:
    """(seconds per step, seconds a run costs once, (seconds per frame, per bead in a frame), where from): the
    bench's step-cost, run-cost and frame-cost rows of the stage's engine (the frame's cost a line through its
    rows' bead counts), else the defaults, said so."""
    mine = [r for r in rows or () if r["engine"] == stage.engine]
    steps = [r["wall_s"] / r["steps"] for r in mine if r["scene"] == "step-cost"]
    once = [r["wall_s"] / r["steps"] for r in mine if r["scene"] == "run-cost"]
    frames = sorted((r["particles"], r["wall_s"] / r["steps"]) for r in mine if r["scene"] == "frame-cost")
    if not steps or not frames:
        why = f"no {stage.engine} step-cost and frame-cost rows in {where}" if rows is not None else \
            f"no bench CSV{where}"
        return DEFAULT_STEP_S, DEFAULT_RUN_S, DEFAULT_FRAME_S, (f"DEFAULT costs of a step, a run and a frame, not "
                                                                f"measured: {why}; `make bench` measures them")
    if len(frames) == 1 or frames[-1][0] == frames[0][0]:
        per_bead = 0.0
        fixed = frames[0][1]
    else:
        (n0, s0), (n1, s1) = frames[0], frames[-1]
        per_bead = max(0.0, (s1 - s0) / (n1 - n0))
        fixed = max(0.0, s0 - per_bead * n0)
    return min(steps), (min(once) if once else DEFAULT_RUN_S), (fixed, per_bead), \
        f"step-cost, run-cost and frame-cost rows of {where}"


def _rate(stage: Stage, rows: list[dict], have_rows: bool, where: str) -> Estimate:
    from granval.external import NOMINAL_RATE
    rows = rows if have_rows else None
    engine_rows = [r for r in rows or () if r["engine"] == stage.engine]
    if not engine_rows:
        why = f"no {stage.engine} rows in {where}" if rows is not None else f"no bench CSV{where}"
        return Estimate(NOMINAL_RATE * stage.workers, f"a NOMINAL {NOMINAL_RATE / 1e6:g} M per worker, not "
                        f"measured: {why}; `make bench` measures it")
    kind, tangential = stage.kind.split("-")
    measured = sorted({r["workers"] for r in engine_rows})
    below = [w for w in measured if w <= stage.workers]
    workers = below[-1] if below else measured[0]
    closest = min((r for r in engine_rows if r["workers"] == workers),
                  key=lambda r: (not r["scene"].startswith(kind + "-"), not r["scene"].endswith("-" + tangential)))
    unit = "thread" if stage.engine == "numba" else "rank"
    source = f"bench row {closest['scene']}, {stage.engine}, {workers} {unit}{'s' * (workers > 1)} of {where}"
    if workers != stage.workers:
        source += f", scaled to {stage.workers} assuming ideal scaling (a lower bound on the time)"
    return Estimate(closest["rate"] * stage.workers / workers, source)


def human_time(seconds: float) -> str:
    if seconds < 1:
        return f"{seconds:.2g} s"
    if seconds < 120:
        return f"{seconds:.0f} s"
    if seconds < 7200:
        return f"{seconds / 60:.0f} min"
    if seconds < 2 * 86400:
        return f"{seconds / 3600:.1f} h"
    return f"{seconds / 86400:.1f} days"


def bench_rows(bench: Path | None) -> tuple[list[dict] | None, str]:
    """(rows, where) of `bench`, or of the default CSV if it exists (else None and where it was looked for)."""
    path = Path(bench) if bench is not None else DEFAULT_BENCH
    if bench is not None or path.exists():
        return read_bench(path), str(path)
    return None, f" at {path}"


def run_seconds(scene: Scene, *, engine: str, threads: int, ranks: int = 1, bench: Path | None = None) -> float:
    """The planned seconds of the run stage (not the settling): what `watch_rate` holds a run to."""
    rows, where = bench_rows(bench)
    run = stages(scene, engine, threads, ranks)[-1]
    return estimate(run, rows, where).seconds(run)


def watch_rate(progress, planned_s: float, total: int, *, after: float = 60.0, factor: float = 3.0, say=print,
               clock=None, sleep=None):
    """Start a daemon thread that, `after` seconds, compares the run's progress (`progress()`: units done of
    `total`, None while it has not started) with the plan's `planned_s` for all of them and says so in one line
    when the run is more than `factor` times slower or faster; returns the thread (its `.said` holds the line).
    `clock` and `sleep`: time.monotonic and time.sleep, or a test's."""
    import threading
    import time as wallclock
    clock, sleep = clock or wallclock.monotonic, sleep or wallclock.sleep

    def watch():
        start = None
        while start is None:                 # the clock starts with the first unit (after the compile)
            done = progress()
            if done is not None and done > 0:
                start, first = clock(), done
            else:
                sleep(0.5)
        while clock() - start < after:
            sleep(min(1.0, after / 10))
        done = progress()
        if done is None or done <= first:
            return
        elapsed = clock() - start
        expected = planned_s * (done - first) / total
        ratio = elapsed / expected if expected > 0 else float("inf")
        if ratio > factor or ratio < 1.0 / factor:
            left = (total - done) * elapsed / (done - first)
            thread.said = (f"granval: note: the run is {ratio:.3g}x {'slower' if ratio > 1 else 'faster'} than "
                           f"planned: {done - first} of {total} frames in {elapsed:.0f} s, the plan expected "
                           f"{expected:.3g} s; at this rate it ends in about {human_time(left)}")
            say(thread.said)

    thread = threading.Thread(target=watch, daemon=True, name="granval-rate-watch")
    thread.said = None
    thread.start()
    return thread


def plan_lines(scene: Scene, *, engine: str, threads: int, ranks: int, bench: Path | None,
               states: Path | None = None) -> list[str]:
    """The cost part of `granval plan`: per stage particles x steps, its rate and time, and the total.
    `bench` None: the default CSV if it exists (else the nominal rate); a given path must exist."""
    rows, where = bench_rows(bench)
    preset = f" at preset {scene.preset}" if scene.preset else ""
    lines = [f"cost of {scene.source}{preset} ({engine}, {threads} thread{'s' * (threads > 1)}"
             + (f", {ranks} rank{'s' * (ranks > 1)}" if engine != "numba" else "") + "):"]
    total_steps, total_s = 0, 0.0
    for stage in stages(scene, engine, threads, ranks, states):
        est = estimate(stage, rows, where)
        cap = "at most " if stage.name.startswith("settle") or stage.at_most or stage.sink else ""
        unit = "thread" if stage.engine == "numba" else "rank"
        lines.append(f"  {stage.name} ({stage.engine}, {stage.workers} {unit}{'s' * (stage.workers > 1)}): {cap}"
                     f"{stage.particles} particles x {stage.steps} steps = {stage.particle_steps:.3e} particle-steps"
                     + (" (the [settle] cap; it stops once the bed is at rest)" if stage.name.startswith("settle")
                        else " (at most: the cut is not made yet)" if stage.at_most
                        else " (at most: the beads the [sink] removes cost nothing from then on)" if stage.sink
                        else ""))
        if stage.note:
            lines.append(f"    {stage.note}")
        lines.append(f"    {cap}~{human_time(est.seconds(stage))} at {est.rate / 1e6:.3g} M particle-steps/s "
                     f"({est.source})")
        lines.append(f"    with {est.step_s * 1e6:.3g} us a step ({human_time(stage.steps * est.step_s)}), "
                     + (f"{est.run_s:.2g} s for the run's files, " if stage.frames else "") +
                     f"and "
                     f"{(est.frame_s[0] + est.frame_s[1] * stage.particles) * 1e3:.3g} ms a frame x {stage.frames} "
                     f"frames ({human_time(stage.frames * (est.frame_s[0] + est.frame_s[1] * stage.particles))}) "
                     f"({est.costs})")
        total_steps += stage.particle_steps
        total_s += est.seconds(stage)
    cap = "at most " if scene.settle is not None or scene.sink is not None else ""
    lines.append(f"  total: {cap}{total_steps:.3e} particle-steps, {cap}~{human_time(total_s)} on this machine")
    return lines
