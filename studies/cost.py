"""What a run will cost before it runs (`granval plan`): its particle-steps and its time on this machine.

A run is its stages: the settling of the bed (Section 2.4, always in the Numba engine; it stops once the bed is at
rest, so its steps are an upper bound, the [settle] cap) and the run itself in the chosen engine. Each stage takes
particles x steps particle-steps, the steps being those the engine takes: `time_step` (dt = tau/N lowered to fit
the output interval) of the scene as it settles (`settling_scene`) and as it runs.

Its time is particle-steps / rate, the rate measured by `granval bench` (a bench CSV, the columns of `bench`) in
the row of the same engine and worker count (threads or ranks) whose scene is closest: the settling bed is a bed at
rest (`bed-<tangential>`), the run a discharging channel (`channel-<tangential>`), the tangential model being
static, history or frictionless (mu = 0); failing that the same kind with another tangential model, then the other
kind. Without a row of that worker count the nearest measured count is scaled linearly (ideal scaling: the time is
then a lower bound). Without a bench CSV the rate is the nominal 5 M particle-steps/s per worker that the LIGGGHTS
checkpoint cadence assumes, labelled as such.
"""
from __future__ import annotations

import csv
import re
from dataclasses import dataclass
from pathlib import Path

from granval.scene import Scene, SceneError

DEFAULT_BENCH = Path("reports/build/bench.csv")
BENCH_KIND = re.compile(r"^(bed|channel)-(static|history|frictionless)$")
NEEDED = ("scene", "engine", "workers", "particle_steps_per_s")


@dataclass(frozen=True)
class Stage:
    name: str          # "settle" or "run"
    engine: str        # "numba" or "liggghts"
    workers: int       # threads (numba) or MPI ranks (liggghts)
    particles: int
    steps: int         # what the engine steps (settle: at most, the cap)
    kind: str          # the bench scene it resembles: bed-static, channel-history, ...

    @property
    def particle_steps(self) -> int:
        return self.particles * self.steps


@dataclass(frozen=True)
class Estimate:
    rate: float        # particle-steps per second
    source: str        # which bench row, or the nominal rate, and how it was used

    def seconds(self, stage: Stage) -> float:
        return stage.particle_steps / self.rate


def _tangential(scene: Scene) -> str:
    from granval.effects import effects_of
    return {0: "frictionless", 1: "static", 2: "history"}[effects_of(scene).tangential]


def stages(scene: Scene, engine: str = "numba", threads: int = 1, ranks: int = 1) -> list[Stage]:
    """The settling (when the scene has a [settle] stage) and the run, with the steps their engine takes."""
    from granval.overrides import settling_scene
    from granval.physics import time_step
    out = []
    if scene.settle is not None:
        bed = settling_scene(scene)
        out.append(Stage("settle", "numba", threads, bed.particles.count, time_step(bed).total_steps,
                         f"bed-{_tangential(bed)}"))
    out.append(Stage("run", engine, threads if engine == "numba" else ranks, scene.particles.count,
                     time_step(scene).total_steps, f"channel-{_tangential(scene)}"))
    return out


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
                if not BENCH_KIND.match(row["scene"] or ""):
                    continue
                try:
                    row = dict(row, workers=int(row["workers"]), rate=float(row["particle_steps_per_s"]))
                except ValueError:
                    raise SceneError(f"--bench {path}, line {k}: workers {row['workers']!r} and "
                                     f"particle_steps_per_s {row['particle_steps_per_s']!r} must be numbers") from None
                if not row["rate"] > 0 or row["workers"] < 1:
                    raise SceneError(f"--bench {path}, line {k}: particle_steps_per_s must be > 0 and workers >= 1")
                rows.append(row)
    except (OSError, UnicodeDecodeError) as err:
        raise SceneError(f"--bench {path}: cannot be read ({getattr(err, 'strerror', None) or err})") from None
    return rows


def estimate(stage: Stage, rows: list[dict] | None, where: str = "") -> Estimate:
    """The rate for `stage` from the bench rows (see the module's rule), or the nominal rate without rows."""
    from granval.liggghts_inputs.runner import NOMINAL_RATE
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
    if seconds < 120:
        return f"{seconds:.0f} s"
    if seconds < 7200:
        return f"{seconds / 60:.0f} min"
    if seconds < 2 * 86400:
        return f"{seconds / 3600:.1f} h"
    return f"{seconds / 86400:.1f} days"


def plan_lines(scene: Scene, *, engine: str, threads: int, ranks: int, bench: Path | None) -> list[str]:
    """The cost part of `granval plan`: per stage particles x steps, its rate and time, and the total.
    `bench` None: the default CSV if it exists (else the nominal rate); a given path must exist."""
    path = Path(bench) if bench is not None else DEFAULT_BENCH
    rows = None
    where = f" at {path}" if bench is None else ""
    if bench is not None or path.exists():
        rows, where = read_bench(path), str(path)
    preset = f" at preset {scene.preset}" if scene.preset else ""
    lines = [f"cost of {scene.source}{preset} ({engine}, {threads} thread{'s' * (threads > 1)}"
             + (f", {ranks} rank{'s' * (ranks > 1)}" if engine == "liggghts" else "") + "):"]
    total_steps, total_s = 0, 0.0
    for stage in stages(scene, engine, threads, ranks):
        est = estimate(stage, rows, where)
        cap = "at most " if stage.name == "settle" else ""
        unit = "thread" if stage.engine == "numba" else "rank"
        lines.append(f"  {stage.name} ({stage.engine}, {stage.workers} {unit}{'s' * (stage.workers > 1)}): {cap}"
                     f"{stage.particles} particles x {stage.steps} steps = {stage.particle_steps:.3e} particle-steps"
                     + (" (the [settle] cap; it stops once the bed is at rest)" if cap else ""))
        lines.append(f"    {cap}~{human_time(est.seconds(stage))} at {est.rate / 1e6:.3g} M particle-steps/s "
                     f"({est.source})")
        total_steps += stage.particle_steps
        total_s += est.seconds(stage)
    cap = "at most " if scene.settle is not None else ""
    lines.append(f"  total: {cap}{total_steps:.3e} particle-steps, {cap}~{human_time(total_s)} on this machine")
    return lines
