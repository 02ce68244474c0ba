"""`granval accuracy`: what accuracy costs in time (the paper's Fig. 10, with the cost axis it lacks).

A sweep over steps per collision N (dt = tau/N, Eq. 17), normal stiffness k_n, integrator (velocity Verlet, RK2)
and friction model (static Eq. 16, history Eqs. 12-15) on a small channel: the ci-sized geometry of
scenes/channel_smooth.toml with stiffer beads. For every case it records the cost of the Numba engine (one thread:
its CPU time, which equals its wall time on an idle core and, unlike wall time, does not grow when other jobs
share the machine) and four errors:
  e       restitution of a single sphere-sphere impact against the closed form (the scene's e, exact in continuous
          time for Eqs. 5 and 10), |e_measured - e| / e, contact starting at a generic phase of the step;
  flow    mass flow rate through the slit (comparison.flow.mass_flow_rate),
  v_exit  mean streamwise velocity of the particles just below the slit (y in [-2D, 0], |x| < slit/2),
  beta    their volume fraction there,
the last three relative to the resolved reference case (k_n = 1e5, N = 50, Verlet, static). The reference's own
block-averaged uncertainty of the flow rate is recorded too: a difference below it is noise, not error.
All channel cases start from one settled bed (settled once with the ci preset's soft beads and cached by
granval.protocol), so they differ only in the numerics.

Output: accuracy.csv (one row per case) and accuracy.png (error against wall time, a Pareto view).
"""
from __future__ import annotations

import csv
import math
import tempfile
import time as wallclock
from pathlib import Path

import numpy as np

from granval.overrides import with_case, with_time
from granval.scene import load_scene, parse_scene
from granval.scenes import scene_path

CHANNEL = scene_path("channel_smooth.toml")
REFERENCE = dict(k_n=1.0e5, N=50, integrator="verlet", tangential="static")
COLUMNS = ("case", "k_n", "N", "integrator", "tangential", "particles", "steps", "wall_s", "cpu_s", "reference",
           "particle_steps_per_s",
           "e", "e_error", "flow_rate", "flow_error", "v_exit", "v_exit_error", "beta_exit", "beta_exit_error",
           "flow_err", "reference_flow_uncertainty")


def cases(quick: bool) -> list[dict]:
    """The sweep: N at the reference k_n for every integrator and friction model, and k_n at N = 50."""
    if quick:
        ref = dict(REFERENCE, k_n=1.0e4)
        out = [dict(ref, N=n) for n in (10, 15, 50)]
        # each friction model is judged against its own resolved run (`finish`): the history model's too
        out += [dict(ref, N=15, integrator="rk2"), dict(ref, N=15, tangential="history"),
                dict(ref, N=50, tangential="history")]
        return out
    out = [dict(REFERENCE, N=n) for n in (10, 15, 20, 30, 50, 100)]
    for integrator, tangential in (("rk2", "static"), ("verlet", "history"), ("rk2", "history")):
        out += [dict(REFERENCE, N=n, integrator=integrator, tangential=tangential) for n in (15, 50)]
    out += [dict(REFERENCE, k_n=k) for k in (1.0e3, 1.0e4)]
    return out


def name_of(c: dict) -> str:
    return f"kn{c['k_n']:.0e}-N{c['N']:g}-{c['integrator']}-{c['tangential']}".replace("+0", "")


# --- the single impact --------------------------------------------------------------------------------------

def impact_restitution(c: dict, e: float = 0.97, radius: float = 0.0015, speed: float = 1.0) -> float:
    """Rebound over approach speed of two equal spheres meeting head on (the normal law alone, Eqs. 5, 10)."""
    return head_on_impact(c, e=e, radius=radius, speed=speed)[0]


def head_on_impact(c: dict, *, e: float = 0.97, radius: float = 0.0015, speed: float = 1.0, friction: float = 0.092,
                   direction=(1.0, 0.0, 0.0)) -> tuple[float, float]:
    """(rebound / approach speed, largest spin after) of two equal spheres meeting head on along `direction`,
    the contact beginning at a generic phase of the step (a gap of 0.37 step before touching), as in a flow."""
    from granval.solver.engine import advance, build_model, initial_state
    from granval.physics import collision_time
    n = np.asarray(direction, float) / np.linalg.norm(direction)
    mass = 2600.0 * 4.0 / 3.0 * math.pi * radius ** 3
    tau = collision_time(e, 0.5 * mass, c["k_n"])
    gap = 0.37 * speed * tau / c["N"]
    vec = lambda a: "[" + ", ".join(repr(float(x)) for x in a) + "]"
    text = f"""
[material]
density = 2600.0
restitution = {e!r}
friction = {friction!r}
[contact]
normal_stiffness = {c['k_n']!r}
tangential = "{c['tangential']}"
[time]
steps_per_collision = {c['N']!r}
integrator = "{c['integrator']}"
duration = {3.0 * tau!r}
output_interval = {3.0 * tau!r}
[gravity]
acceleration = [0.0, 0.0, 0.0]
[[particles]]
position = [0.0, 0.0, 0.0]
velocity = {vec(0.5 * speed * n)}
radius = {radius!r}
[[particles]]
position = {vec((2.0 * radius + gap) * n)}
velocity = {vec(-0.5 * speed * n)}
radius = {radius!r}
"""
    model = build_model(parse_scene(text))
    state = initial_state(model)
    advance(model, state, model.timestep.total_steps)
    spin = float(np.abs(state.w).max()) if state.w.size else 0.0
    return float((state.v[1] - state.v[0]) @ n) / speed, spin


# --- the channel --------------------------------------------------------------------------------------------

def channel_bed(cache: Path, quick: bool):
    """The ci channel opened from its settled bed (settled once with the ci preset's soft beads, then cached)."""
    from granval.protocol import prepare
    scene = load_scene(CHANNEL, "ci")
    opened, _ = prepare(scene, cache, progress=False, log=print)
    duration = 0.15 if quick else 0.25
    return with_time(opened, duration=duration, output_interval=1.0 / 120.0)


def exit_statistics(traj, slit: float, t_start: float) -> tuple[float, float]:
    """(<v_y>, beta) of the particles just below the slit: y in [-2D, 0], |x| < slit/2, frames after t_start."""
    d = 2.0 * float(np.mean(traj.radius))
    depth = float(traj.box_hi[2] - traj.box_lo[2])
    volume = slit * depth * 2.0 * d
    speeds, fractions = [], []
    for k in np.flatnonzero(traj.time >= t_start):
        x = traj.position[k]
        inside = (x[:, 1] > -2.0 * d) & (x[:, 1] <= 0.0) & (np.abs(x[:, 0]) < 0.5 * slit)
        fractions.append(float(np.sum(4.0 / 3.0 * math.pi * traj.radius[inside] ** 3)) / volume)
        if inside.any():
            speeds.append(traj.velocity[k][inside, 1])
    v = float(np.mean(np.concatenate(speeds))) if speeds else float("nan")
    return v, float(np.mean(fractions))


def run_channel(scene, c: dict, folder: Path) -> dict:
    from granval.comparison.flow import mass_flow_rate
    from granval.solver.engine import run_scene
    from granval.trajectory import read_trajectory
    from granval.solver.engine import advance, build_model, initial_state
    s = with_case(scene, c)
    out = folder / f"{name_of(c)}.h5"
    warm = build_model(s)           # compile (or load) the case's kernels outside the measurement
    advance(warm, initial_state(warm), 1)
    cpu = wallclock.process_time()
    meta = run_scene(s, out, progress=False)
    cpu = wallclock.process_time() - cpu
    traj = read_trajectory(out)
    t_start = 0.06 if s.time.duration < 0.2 else 0.1
    flow = mass_flow_rate(traj, 0.0, t_start=t_start, n_blocks=5)
    v, beta = exit_statistics(traj, s.hopper.slit, t_start)
    out.unlink(missing_ok=True)
    return dict(particles=s.particles.count, steps=meta["steps"], wall_s=meta["wall_s"], cpu_s=cpu,
                particle_steps_per_s=meta["particle_steps_per_s"], flow_rate=flow.rate, flow_err=flow.err,
                v_exit=v, beta_exit=beta)


# --- the study ----------------------------------------------------------------------------------------------

def run_study(*, quick: bool = False, out_dir: Path = Path("reports/build"),
              cache: Path = Path("runs/accuracy/states"), say=print) -> list[dict]:
    import numba
    numba.set_num_threads(1)  # the cost axis is one core's time: CPU time, robust on a shared machine
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    bed = channel_bed(cache, quick)
    todo = cases(quick)
    ref_case = dict(REFERENCE, k_n=1.0e4) if quick else REFERENCE  # quick: a softer, cheaper reference
    rows = []
    t0 = wallclock.perf_counter()
    with tempfile.TemporaryDirectory(prefix="granval-accuracy-") as tmp:
        for c in todo:
            row = dict(case=name_of(c), **c)
            row["e"] = impact_restitution(c)
            row["e_error"] = abs(row["e"] - 0.97) / 0.97
            row.update(run_channel(bed, c, Path(tmp)))
            rows.append(row)
            say(f"accuracy: {row['case']:32} {row['cpu_s']:7.1f} s CPU  e = {row['e']:.5f}  "
                f"flow = {row['flow_rate']:.4g} kg/s  v_exit = {row['v_exit']:.4g} m/s  beta = {row['beta_exit']:.4g}"
                f"  ({wallclock.perf_counter() - t0:.0f} s so far)")
    finish(rows, ref_case, out_dir)
    say(answer(rows, ref_case))
    say(f"wrote {out_dir / 'accuracy.csv'} and {out_dir / 'accuracy.png'}")
    return rows


def finish(rows: list[dict], ref_case: dict, out_dir: Path):
    """Errors, CSV and figure. Each friction model is measured against its own resolved run (the reference's k_n,
    N and integrator with that model): the static and history models differ in their physics (Appendix A), and
    that difference is not a numerical error."""
    refs = {t: next((r for r in rows if r["case"] == name_of(dict(ref_case, tangential=t))), None)
            for t in {r["tangential"] for r in rows}}
    for r in rows:
        ref = refs[r["tangential"]]
        if ref is None:
            raise ValueError(f"no reference run {name_of(dict(ref_case, tangential=r['tangential']))} in the sweep")
        r["reference"] = ref["case"]
        for key in ("flow_rate", "v_exit", "beta_exit"):
            err = key.replace("_rate", "") + "_error"
            r[err] = abs(float(r[key]) - float(ref[key])) / abs(float(ref[key]))
        r["reference_flow_uncertainty"] = float(ref["flow_err"]) / float(ref["flow_rate"])
    with open(out_dir / "accuracy.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=COLUMNS)
        w.writeheader()
        for r in rows:
            w.writerow({k: r.get(k, "") for k in COLUMNS})
    plot(rows, out_dir / "accuracy.png", name_of(ref_case))


def from_csv(path: Path, *, quick: bool = False, out_dir: Path | None = None, say=print) -> list[dict]:
    """Errors, CSV and figure again from a study's saved raw values (no run): `granval accuracy --from-csv`.
    A file that is not such a CSV raises ValueError naming it, the line and the column."""
    rows = read_study(Path(path))
    ref_case = dict(REFERENCE, k_n=1.0e4) if quick else REFERENCE
    try:
        finish(rows, ref_case, Path(out_dir or Path(path).parent))
    except ValueError as err:
        raise ValueError(f"{path}: {err}") from None
    say(answer(rows, ref_case))
    return rows


# the raw values finish() and answer() need of every row
RAW_COLUMNS = ("case", "k_n", "N", "integrator", "tangential", "cpu_s", "e_error", "flow_rate", "flow_err",
               "v_exit", "beta_exit")


def read_study(path: Path) -> list[dict]:
    """The rows of a saved accuracy.csv, numbers as floats; refused in one line where it is not one."""
    text_columns = ("case", "integrator", "tangential", "reference")
    if not path.is_file():
        raise ValueError(f"{path}: no such accuracy CSV")
    try:
        with open(path, newline="") as f:
            reader = csv.DictReader(f)
            missing = [c for c in RAW_COLUMNS if c not in (reader.fieldnames or ())]
            if missing:
                raise ValueError(f"{path}: not an accuracy CSV of granval accuracy: no column {missing[0]!r}")
            rows = []
            for line, r in enumerate(reader, start=2):
                row = {}
                for k, v in r.items():
                    if v in ("", None) or k is None:
                        continue
                    try:
                        row[k] = v if k in text_columns else float(v)
                    except ValueError:
                        raise ValueError(f"{path}: line {line}, column {k!r}: {v!r} is not a number") from None
                rows.append(row)
    except UnicodeDecodeError:
        raise ValueError(f"{path}: not an accuracy CSV of granval accuracy: not text") from None
    if not rows:
        raise ValueError(f"{path}: the accuracy CSV has no rows")
    return rows


def answer(rows: list[dict], ref_case: dict) -> str:
    """How much faster N = 15 is than N = 50, and what it costs in accuracy (same k_n, integrator, friction)."""
    lines = ["", "N = 15 against N = 50 (same k_n, integrator and friction model):"]
    by = {r["case"]: r for r in rows}
    for integrator in ("verlet", "rk2"):
        for tangential in ("static", "history"):
            a = by.get(name_of(dict(ref_case, N=15, integrator=integrator, tangential=tangential)))
            b = by.get(name_of(dict(ref_case, N=50, integrator=integrator, tangential=tangential)))
            if a is None or b is None:
                continue
            lines.append(
                f"  {integrator:6} {tangential:8} speed-up {b['cpu_s'] / a['cpu_s']:.2f}x; e error "
                f"{a['e_error']:.2%} (N = 50: {b['e_error']:.2%}); flow {a['flow_error']:.1%} (N = 50: "
                f"{b['flow_error']:.1%}), v_exit {a['v_exit_error']:.1%}, beta {a['beta_exit_error']:.1%} "
                f"vs {a['reference']}; its flow uncertainty {a['reference_flow_uncertainty']:.1%}")
    return "\n".join(lines)


def plot(rows: list[dict], path: Path, reference: str):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(2, 2, figsize=(10, 8), sharex=True)
    panels = [("e_error", "restitution e (single impact)"), ("flow_error", "mass flow rate"),
              ("v_exit_error", "<v> below the slit"), ("beta_exit_error", "beta below the slit")]
    styles = {("verlet", "static"): ("o", "C0"), ("rk2", "static"): ("s", "C1"),
              ("verlet", "history"): ("^", "C2"), ("rk2", "history"): ("D", "C3")}
    floor = rows[0].get("reference_flow_uncertainty", 0.0)
    for ax, (key, title) in zip(axes.ravel(), panels):
        for (integrator, tangential), (marker, colour) in styles.items():
            sel = [r for r in rows if r["integrator"] == integrator and r["tangential"] == tangential]
            if not sel:
                continue
            if key != "e_error":  # a reference has no error against itself: it is marked on the axis instead
                for r in sel:
                    if r["case"] == r.get("reference"):
                        ax.axvline(r["cpu_s"], color=colour, lw=0.8, ls=":")
                sel = [r for r in sel if r["case"] != r.get("reference")]
            ax.scatter([r["cpu_s"] for r in sel], [max(r[key], 1e-6) for r in sel], marker=marker, color=colour,
                       label=f"{integrator}, {tangential}")
            for r in sel:
                tag = f"N={r['N']:g}" + ("" if r["k_n"] == rows[0]["k_n"] else f", k={r['k_n']:.0e}")
                ax.annotate(tag, (r["cpu_s"], max(r[key], 1e-6)), fontsize=7, xytext=(3, 3),
                            textcoords="offset points")
        if key != "e_error" and floor > 0:
            ax.axhline(floor, color="grey", ls="--", lw=1, label="reference flow-rate uncertainty")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_title(title)
        ax.set_ylabel("relative error")
        ax.grid(True, which="both", alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel("one core's time for the run, s (Numba CPU time)")
    axes[0, 0].legend(fontsize=8)
    fig.suptitle(f"Accuracy against cost: error against each friction model's {reference.replace('-static', '')} run"
                 " (dotted lines)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


# --- accuracy against cost, as a user asks it (the softened presets' ladder, granval/matrix.toml [softening]) ------

CHEAPEST_COLUMNS = ("case", "tangential", "engine", "integrator", "normal_stiffness", "steps_per_collision", "tag",
                    "within", "limit_percent", "worst_quantity", "worst_error_percent", "worst_ci_low",
                    "worst_ci_high", "candidates", "qualifying", "cost_h_per_simulated_s", "wall_h_per_simulated_s",
                    "particles", "cost_source")


def with_cost(rows: list[dict], bench=None) -> list[dict]:
    """Each row's cost per simulated second on this machine: its particle-steps per simulated second over the
    bench's idle rate for its engine and worker count (studies/cost.py's closest row: a channel of its friction
    model; the nominal rate, labelled, without a bench CSV). The make pipeline runs Numba on one thread."""
    from granval.studies.cost import Stage, estimate, read_bench
    bench_rows = read_bench(Path(bench)) if bench else None
    where = str(bench) if bench else ""
    out = []
    for r in rows:
        tangential = r["tangential"] if r["tangential"] in ("static", "history") else "frictionless"
        stage = Stage("run", r["engine"], int(r.get("workers") or 1), int(r["particles"]), 1,
                      f"channel-{tangential}")
        est = estimate(stage, bench_rows, where)
        out.append(dict(r, cost_h_per_simulated_s=r["particle_steps_per_simulated_s"] / est.rate / 3600.0,
                        cost_source=est.source))
    return out


def cheapest_table(rows: list[dict], limit: float = 5.0) -> list[dict]:
    """comparison/soft.py's `cheapest_within` with the cost's source beside each answer."""
    from granval.comparison.soft import cheapest_within
    sources = {(r["case"], r["tag"]): r.get("cost_source", "") for r in rows}
    return [dict(c, cost_source=sources.get((c["case"], c["tag"]), "")) for c in cheapest_within(rows, limit)]


def read_cheapest(path) -> list[dict]:
    """The rows of a cheapest-within-5.csv (granval cheapest-within); ValueError naming the file where it is not one."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"--accuracy {path}: no such file (make softening PRESET=flow writes cheapest-within-5.csv)")
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        missing = [c for c in ("case", "tangential", "normal_stiffness", "steps_per_collision", "within",
                               "limit_percent") if c not in (reader.fieldnames or ())]
        if missing:
            raise ValueError(f"--accuracy {path}: not a cheapest-within CSV: no column {missing[0]!r}")
        return list(reader)


def accuracy_plan_lines(scene, path, *, engine: str, threads: int, ranks: int, bench=None) -> list[str]:
    """`granval plan --accuracy CSV`: for the scene planned, per friction model the cheapest measured setting within
    the limit, and what it costs per simulated second for this scene on this machine (its particles, dt = tau / N at
    that k_n and N; the bench's rate as `granval plan`'s cost)."""
    from granval.overrides import with_case
    from granval.studies.cost import estimate, read_bench, stages
    case = Path(scene.source).stem
    rows = [r for r in read_cheapest(path) if r["case"] == case]
    if not rows:
        cases = sorted({r["case"] for r in read_cheapest(path)})
        return [f"accuracy ({path}): no measured setting for {case} (the file has {', '.join(cases) or 'none'})"]
    bench_rows = read_bench(Path(bench)) if bench else None
    lines = [f"accuracy of {case} ({path}, every quantity's {100 * 0.9:.0f} % interval against k_n = 1e5 N/m, "
             "N = 50):"]
    for r in rows:
        k_n, n = float(r["normal_stiffness"]), float(r["steps_per_collision"])
        setting = with_case(scene, dict(k_n=k_n, N=n, integrator=r.get("integrator") or "verlet",
                                        tangential=r["tangential"]))
        run = stages(setting, engine, threads, ranks)[-1]
        est = estimate(run, bench_rows, str(bench) if bench else "")
        simulated = setting.time.duration
        hours = est.seconds(run) / simulated / 3600.0      # as `granval plan` times the run
        within = (f"within {float(r['limit_percent']):g} %" if r["within"] == "yes" else
                  f"no cheaper setting measured within {float(r['limit_percent']):g} % (the reference)")
        lines.append(f"  {r['tangential']}: k_n >= {k_n:g}, N >= {n:g}: {within} at {hours:.3g} h per simulated "
                     f"second on this machine ({est.source})")
    return lines


def accuracy_cost_figure(rows: list[dict], case: str, path, limit: float = 5.0):
    """Error against cost per simulated second for one scene: one panel per quantity, each point a (k_n, N,
    integrator, friction model) with its interval, the bench's cost (filled) and the runs' wall clock (open, an
    upper bound: a shared machine), the +-limit % lines."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    mine = [r for r in rows if r["case"] == case]
    if not mine:
        raise ValueError(f"no rows of case {case!r} in the softening table")
    quantities = list(dict.fromkeys(r["quantity"] for r in mine))
    fig, axes = plt.subplots(2, (len(quantities) + 1) // 2, figsize=(12, 7), sharex=True, squeeze=False)
    styles = {"static": ("o", "C0"), "history": ("^", "C2")}
    for ax, q in zip(axes.ravel(), quantities):
        for r in (r for r in mine if r["quantity"] == q):
            marker, colour = styles.get(r["tangential"], ("s", "C3"))
            x, wall = float(r["cost_h_per_simulated_s"]), float(r["wall_s_per_simulated_s"]) / 3600.0
            y, lo, hi = float(r["error_percent"]), float(r["ci_low"]), float(r["ci_high"])
            ax.errorbar([x], [y], yerr=[[y - lo], [hi - y]], fmt=marker, color=colour, capsize=2,
                        mfc=colour if r["role"] != "reference" else "white")
            if np.isfinite(wall):
                ax.plot([x, wall], [y, y], ls=":", color=colour, lw=0.8)
                ax.plot([wall], [y], marker=marker, mfc="none", color=colour, alpha=0.6)
            ax.annotate(f"{float(r['normal_stiffness']):.0e}/N{float(r['steps_per_collision']):g}"
                        + ("" if r["integrator"] == "verlet" else f" {r['integrator']}"), (x, y), fontsize=6,
                        xytext=(3, 3), textcoords="offset points")
        for sign in (-1, 1):
            ax.axhline(sign * limit, color="grey", ls="--", lw=1)
        ax.axhline(0, color="0.6", lw=0.6)
        ax.set_xscale("log")
        ax.set_title(q, fontsize=9)
        ax.set_ylabel("error against k_n = 1e5, N = 50 (%)", fontsize=8)
        ax.grid(alpha=0.3, which="both")
    for ax in axes.ravel()[len(quantities):]:
        ax.axis("off")
    for ax in axes[-1]:
        ax.set_xlabel("h per simulated second (filled: bench rate; open: wall clock)", fontsize=8)
    handles = [plt.Line2D([], [], marker=m, color=c, ls="none", label=t) for t, (m, c) in styles.items()]
    handles.append(plt.Line2D([], [], color="grey", ls="--", label=f"+-{limit:g} %"))
    axes[0, 0].legend(handles=handles, fontsize=7)
    fig.suptitle(f"{case}: accuracy against cost (intervals {100 * float(mine[0]['level']):.0f} % from the replicas)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
