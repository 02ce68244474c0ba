"""Section 4.3: what overly soft beads do, from runs of either engine (engine-blind, settings from the run's scene).

- `exit_statistics`: one run's m-dot through the slit and <v>, beta just below the hopper exit (noise.py's
  `exit_window` and `exit_estimates`), with their Flyvbjerg-Petersen errors and the run's k_n, N and warm cost.
- `percent_errors`: Fig. 10's errors of a run against the resolved reference, 100 (|q| / |q_ref| - 1), positive
  when the run's magnitude is larger (the paper's sign), the standard error propagated from both runs:
      s_e = 100 |q / q_ref| sqrt((s_q / q)^2 + (s_ref / q_ref)^2).
- `free_fall_scale`: Fig. 11's correction of a curtain's beta(x, y) for beads too soft by errors e_beta and e_v at
  the exit. Below the exit each column of the curtain carries a constant flux beta v, and the beads fall freely,
  v(y)^2 = v0^2 + 2 g (y0 - y). At the exit the corrected beta0 and v0 are the simulated ones over (1 + e_beta) and
  (1 + e_v); further down the corrected, slower beads have dilated less:
      beta_c / beta = [1 / ((1 + e_beta)(1 + e_v))] sqrt(v0^2 + 2 g h) / sqrt(v0^2 / (1 + e_v)^2 + 2 g h),
  h = y0 - y: 1 / (1 + e_beta) at the exit, tending to 1 / ((1 + e_beta)(1 + e_v)) (the m-dot error) far below.
- `kn_row`: Fig. 9's row of a curtain run (the whole row holding y = -38.1 mm, else the lowest whole row).
- `ladder_rows`, `softening_rows`: the errors of a ladder of runs (Fig. 10's exit statistics; the six Appendix A
  quantities of the softened presets) with the replicas of each tag pooled (`equivalence.pooled`: the within-run
  errors, widened where the beds scatter beyond them) and a 90 % interval (`relative_error`); each run against the
  resolved reference (k_n = 1e5 N/m, N = 50) of its own friction model, since the static and history models differ
  in their physics, not only in their numerics.
- `cheapest_within`: per case and friction model, the cheapest setting whose every quantity's interval lies within
  +-5 % of the reference (the paper's "less than 5 % for all relevant quantities"), the rule fixed before the runs.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from granval.comparison.noise import EXIT_QUANTITIES, exit_estimates, exit_window
from granval.comparison.profiles import mean_diameter
from granval.comparison.runstats import _plain

MIDPOINT = -0.0381          # m below the slit: the curtain's midpoint, where Fig. 9 is taken
LEVEL = 0.90                # the errors' two-sided intervals (equivalence.py's: TOST at 5 %)
LIMIT = 5.0                 # %: the paper's accuracy standard (Section 4.2)
RESOLVED = (1.0e5, 50.0)    # (k_n, N) of the paper's resolved runs (Section 3.2, Fig. 10's reference)
PLUG_SCALED = ("u_mean",)   # <u> is antisymmetric and small: its error is a share of the reference's plug speed
SOFTENING_COLUMNS = ("preset", "tangential", "normal_stiffness", "steps_per_collision", "quantity", "error_percent",
                     "ci_low", "ci_high",
                     # after the fixed columns: what the row is, and its cost
                     "case", "engine", "integrator", "role", "tag", "reference", "replicas", "reference_replicas",
                     "level", "workers", "particles", "particle_steps_per_simulated_s", "wall_s_per_simulated_s")
COST_KEYS = ("engine", "run_seconds", "compile_seconds", "steps", "dt", "particle_steps_per_s", "settled_at_rest",
             "settled_max_speed")


def exit_statistics(traj) -> dict:
    """m-dot, <v> and beta just below the exit of one run, their errors, and what the run was (JSON-ready)."""
    from granval.comparison.from_scene import settings_of
    from granval.overrides import scene_of_run
    scene = scene_of_run(traj.attrs)
    if scene is None or scene.hopper is None:
        raise ValueError("the run carries no scene with a [hopper]: no exit to take statistics below")
    s = settings_of(traj, scene)
    slit_y = s.slit_y if s.slit_y is not None else scene.hopper.y
    d = mean_diameter(traj)
    x_range, y_window = exit_window(scene, slit_y, d)
    estimates = exit_estimates(traj, x_range=x_range, y_window=y_window, t_start=s.t_start, slit_y=slit_y,
                               depth=s.depth)
    attrs = traj.attrs
    info = {key: _plain(attrs[key]) for key in COST_KEYS if key in attrs}
    info.update(normal_stiffness=scene.contact.normal_stiffness, steps_per_collision=scene.time.steps_per_collision,
                integrator=scene.time.integrator, angle=scene.hopper.angle, duration=scene.time.duration, free_particles=int((~traj.fixed).sum()),
                preset=str(_plain(attrs.get("preset", "")) or ""), diameter=d,
                **bed_height(traj, scene, slit_y, s.t_start, s.y_window, s.depth))
    return dict(info=info, window=dict(x_range=list(x_range), y_window=list(y_window), slit_y=slit_y,
                                       t_start=s.t_start, depth=s.depth),
                exit={q: dict(value=float(b.value.ravel()[0]), se=float(b.se.ravel()[0]), dof=int(b.dof.ravel()[0]),
                              plateau=bool(b.plateau.ravel()[0])) for q, b in estimates.items()})


def bed_height(traj, scene, slit_y: float, t_start: float, y_window, depth) -> dict:
    """The bed's height above the slit while the channel flows (m), on the measure granval drain's critical height
    is taken on (Section 3.2): the bed's surface, where the volume fraction of 1 D layers across the channel, going
    up from the [statistics] window to the drag zone's lower edge, falls below half its bulk (comparison/surface.py
    `trajectory_surface`, as each Appendix A run's statistics take it). `bed_height` its mean over the frames from
    t_start, `bed_low` its lowest frame (what H_c is judged against), `bed_measure` "surface"; NaN without a
    window."""
    from granval.comparison.surface import trajectory_surface
    if not y_window:
        return dict(bed_height=math.nan, bed_low=math.nan, bed_measure="surface")
    top = trajectory_surface(traj, y_window=y_window, t_start=t_start, base=slit_y, depth=depth,
                             zone_bottom=float(scene.drag.lo[1]) if scene.drag is not None else None)
    return dict(bed_height=top.mean, bed_low=top.low, bed_measure="surface")


def run_exit_statistics(run) -> dict:
    from granval.trajectory import read_trajectory
    return dict(run=str(run), **exit_statistics(read_trajectory(run)))


def percent_errors(run: dict, reference: dict) -> dict:
    """{quantity: (error %, its standard error %)} of a run's exit statistics against the reference's."""
    out = {}
    for q in EXIT_QUANTITIES:
        a, r = run["exit"][q], reference["exit"][q]
        ratio = abs(a["value"]) / abs(r["value"]) if r["value"] else math.nan
        with np.errstate(divide="ignore", invalid="ignore"):
            rel = math.hypot(a["se"] / a["value"], r["se"] / r["value"]) if a["value"] and r["value"] else math.nan
        out[q] = (100.0 * (ratio - 1.0), 100.0 * ratio * rel)
    return out


def free_fall_scale(drop, v0: float, e_beta: float, e_v: float, g: float = 9.81):
    """beta_corrected / beta at a drop h = y0 - y below the exit row (module docstring), for fractional errors
    e_beta, e_v (0.38, 0.27 in the paper) and the simulated exit speed v0 (m/s)."""
    h = np.maximum(np.asarray(drop, float), 0.0)
    simulated = np.sqrt(v0 ** 2 + 2.0 * g * h)
    corrected = np.sqrt((v0 / (1.0 + e_v)) ** 2 + 2.0 * g * h)
    return simulated / ((1.0 + e_beta) * (1.0 + e_v) * corrected)


def scaled_curtain(stats: dict, e_beta: float, e_v: float, g: float = 9.81) -> dict:
    """Fig. 11: the curtain's beta(x) at its Fig. 6 heights scaled by `free_fall_scale`, the exit being its top
    row (v0 = that row's |<v>|). Returns the heights' scale factors and scaled centreline beta."""
    rows = stats["rows"]
    y0, v0 = rows["y"][0], abs(rows["v_mean"][0])
    out = []
    for h in stats["heights"]:
        k = rows["iy"].index(h["iy"])
        factor = float(free_fall_scale(y0 - rows["y"][k], v0, e_beta, e_v, g))
        out.append(dict(iy=h["iy"], y=rows["y"][k], paper_y=h.get("paper_y"), factor=factor,
                        beta_centre=rows["beta_centre"][k], scaled_centre=factor * rows["beta_centre"][k]))
    return dict(v0=v0, y0=y0, e_beta=e_beta, e_v=e_v, heights=out)


def kn_row(stats: dict) -> tuple[dict, bool]:
    """The whole row of a curtain run's statistics at the midpoint y = -38.1 mm (True), else its lowest whole row
    (False): a partial row at the box's bottom edge is never read (curtain.row_at)."""
    from granval.comparison.curtain import row_at
    rows, slit = stats["rows"], stats["setting"]["slit_y"]
    row = row_at(rows, slit + MIDPOINT)
    if row is not None:
        return row, True
    whole = [k for k in range(len(rows["iy"])) if not rows.get("partial", [False] * len(rows["iy"]))[k]]
    return {key: rows[key][whole[-1]] for key in rows}, False


# --- ladders of runs against their resolved references ---------------------------------------------------------

def scalar(stats: dict, quantity: str) -> tuple[float, float, float]:
    """(value, se, dof) of one run's `quantity`: an exit statistic (exit.json) as it is; of a channel run
    (stats.json) the mass flow rate as it is and a profile reduced across the window's bins: <u> as the mean of
    sign(x) <u>(x) (its antisymmetric part, the flow toward the centre line), the others as their mean. The se of a
    bin mean is the bins' mean se (the bins' errors correlate: a bound), its dof the bins' smallest."""
    if "exit" in stats:
        e = stats["exit"][quantity]
        return float(e["value"]), float(e["se"]), float(e["dof"])
    est = stats["estimates"][quantity]
    value, se, dof = (np.asarray(est[k], float) for k in ("value", "se", "dof"))
    if quantity == "u_mean":
        value = value * np.sign(np.asarray(stats["estimates"]["x_over_W"], float))
    ok = np.isfinite(value) & np.isfinite(se) & (dof > 0)
    if not ok.any():
        return math.nan, math.nan, 0.0
    return float(value[ok].mean()), float(se[ok].mean()), float(dof[ok].min())


def pooled_scalar(runs: list[dict], quantity: str):
    """The replicas' pooled estimate of `quantity` (equivalence.pooled over their scalars)."""
    from granval.comparison.equivalence import pooled
    values, ses, dofs = zip(*(scalar(r, quantity) for r in runs))
    return pooled(np.array(values), np.array(ses), np.array(dofs))


def relative_error(a, b, scale: float | None = None, level: float = LEVEL) -> tuple[float, float, float, float]:
    """(error %, its se, interval low, high) of estimate `a` against the reference `b`: 100 (|a| / |b| - 1), the
    se propagated from both (Welch-Satterthwaite dof); with `scale` (the reference's plug speed) 100 (a - b) / scale."""
    from scipy import stats as st
    av, bv, sa, sb = (float(np.ravel(x)[0]) for x in (a.value, b.value, a.se, b.se))
    da, db = float(np.ravel(a.dof)[0]), float(np.ravel(b.dof)[0])
    with np.errstate(divide="ignore", invalid="ignore"):
        if scale is None:
            ratio = abs(av) / abs(bv) if bv else math.nan
            va, vb = (sa / av) ** 2 if av else math.nan, (sb / bv) ** 2 if bv else math.nan
            error, se = 100.0 * (ratio - 1.0), 100.0 * ratio * math.sqrt(va + vb)
        else:
            va, vb = sa ** 2, sb ** 2
            error, se = 100.0 * (av - bv) / scale, 100.0 * math.sqrt(va + vb) / scale
        dof = (va + vb) ** 2 / (va ** 2 / da + vb ** 2 / db) if (va + vb) > 0 else math.inf
    half = float(st.t.ppf(0.5 + level / 2.0, dof)) * se if np.isfinite(se) and dof > 0 else math.nan
    return error, se, error - half, error + half


def _groups(runs: list[dict]) -> dict[tuple[str, str], list[dict]]:
    """(case, tag) -> its replicas' statistics, in the order given (the names of granval/matrix.py)."""
    from granval.matrix import parse_name
    out: dict[tuple[str, str], list[dict]] = {}
    for r in runs:
        case, _, tag = parse_name(r["run"])
        out.setdefault((case, tag), []).append(r)
    return out


def _model(tag: str, info: dict) -> tuple[str, str, str]:
    """(engine, tangential, integrator) of a run: the integrator it records, else its tag's (rk2), else Verlet."""
    from granval.matrix import parse_tag
    t = parse_tag(tag) if tag else None
    engine = t.engine if t else str(info.get("engine", ""))
    tangential = t.tangential if t else str(info.get("tangential", ""))
    asked = dict(zip(t.options[::2], t.options[1::2])).get("--integrator") if t else None
    return engine, tangential, str(info.get("integrator") or asked or "verlet")


def _setting(info: dict) -> tuple[float, float]:
    return float(info["normal_stiffness"]), float(info["steps_per_collision"])


def _references(groups: dict, resolved: tuple[float, float] | None) -> dict[tuple[str, str], tuple[str, str]]:
    """(case, tangential) -> the (case, tag) of its resolved reference: Numba's run at `resolved` (k_n, N) with that
    friction model, velocity Verlet's where an RK2 run shares the setting (the scenes' integrator; RK2 is a point
    judged against it); a case's other models (LIGGGHTS', law variants) are judged against it too."""
    candidates = []
    for (case, tag), runs in groups.items():
        engine, tangential, integrator = _model(tag, runs[0]["info"])
        if engine == "numba" and "law" not in tag and (resolved is None or _setting(runs[0]["info"]) == resolved):
            candidates.append((integrator != "verlet", case, tangential, tag))
    out = {}
    for _, case, tangential, tag in sorted(candidates, key=lambda c: c[0]):    # stable: Verlet's first
        out.setdefault((case, tangential), (case, tag))
    return out


def _reference_of(refs: dict, case: str, tangential: str, tag: str) -> tuple[str, str]:
    key = (case, tangential) if (case, tangential) in refs else next((k for k in refs if k[0] == case), None)
    if key is None:
        raise ValueError(f"no resolved reference run (k_n = {RESOLVED[0]:g} N/m, N = {RESOLVED[1]:g}) of case "
                         f"{case!r} among the statistics: {tag} has nothing to be judged against")
    return refs[key]


def _cost(runs: list[dict]) -> dict:
    """Particles, particle-steps and warm seconds per simulated second of a tag (the replicas' mean)."""
    def mean(key):
        values = [float(r["info"][key]) for r in runs if r["info"].get(key) is not None]
        return float(np.mean(values)) if values else math.nan
    particles, dt = mean("free_particles"), mean("dt")
    simulated = mean("steps") * dt           # the flow the engine stepped through (the run's own dt)
    return dict(particles=particles, particle_steps_per_simulated_s=particles / dt,
                wall_s_per_simulated_s=mean("run_seconds") / simulated)


def softening_rows(runs: list[dict], prices: dict[str, str] | None = None, *, resolved=RESOLVED,
                   level: float = LEVEL) -> list[dict]:
    """One row per case, tag and quantity (SOFTENING_COLUMNS): the error of the tag's replicas pooled against its
    friction model's resolved reference, in %, with its `level` interval. `prices`: tag -> the published preset whose
    (k_n, N) it runs (role "preset"); the references have role "reference" (error 0, their own noise), the rest
    "ladder". Quantities: those of the runs (the six of Appendix A, or Fig. 10's three at the exit)."""
    from granval.comparison.noise import EXIT_QUANTITIES, QUANTITIES
    prices = prices or {}
    groups = _groups(runs)
    refs = _references(groups, resolved)
    rows = []
    for (case, tag), group in groups.items():
        info = group[0]["info"]
        engine, tangential, integrator = _model(tag, info)
        ref_key = _reference_of(refs, case, tangential, tag)
        reference = groups[ref_key]
        is_ref = (case, tag) == ref_key
        role = "reference" if is_ref else ("preset" if tag in prices else "ladder")
        k_n, n = _setting(info)
        plug = abs(float(pooled_scalar(reference, "v_mean").value))
        for q in (EXIT_QUANTITIES if "exit" in group[0] else QUANTITIES):
            a, b = pooled_scalar(group, q), pooled_scalar(reference, q)
            if is_ref:                 # the reference against itself: no error, and its own noise
                b = dataclasses.replace(b, se=np.zeros_like(b.se), dof=np.full_like(b.dof, np.inf))
            error, se, lo, hi = relative_error(a, b, plug if q in PLUG_SCALED else None, level)
            rows.append(dict(preset=prices.get(tag, ""), tangential=tangential, normal_stiffness=k_n,
                             steps_per_collision=n, quantity=q, error_percent=error, ci_low=lo, ci_high=hi,
                             error_se=se, value=float(np.ravel(a.value)[0]), value_se=float(np.ravel(a.se)[0]),
                             case=case, engine=engine, integrator=integrator, role=role, tag=tag,
                             reference=ref_key[1], replicas=len(group), reference_replicas=len(reference),
                             level=level, workers=int(info.get("ranks") or 1) if engine == "liggghts" else 1,
                             **_cost(group)))
    return rows


def within_limit(row: dict, limit: float = LIMIT) -> bool:
    """Whether a softening row's interval lies wholly within +-limit % (a NaN bound is not within)."""
    return bool(np.isfinite(row["ci_low"]) and np.isfinite(row["ci_high"])
                and -limit <= row["ci_low"] and row["ci_high"] <= limit)


def cheapest_within(rows: list[dict], limit: float = LIMIT, cost: str = "cost_h_per_simulated_s") -> list[dict]:
    """Per case and friction model: the cheapest setting (by `cost`, else particle-steps per simulated second)
    whose every quantity's interval lies within +-limit % of the reference. The reference is no candidate (it is
    within by definition); where no other setting qualifies, the answer is the reference itself (`within` says so)."""
    settings: dict[tuple, list[dict]] = {}
    for r in rows:
        key = (r["case"], r["tangential"], r["engine"], r["integrator"], r["normal_stiffness"],
               r["steps_per_collision"], r["role"], r["tag"])
        settings.setdefault(key, []).append(r)

    def price(group):
        c = group[0].get(cost)
        return float(c) if c is not None and np.isfinite(float(c)) else float(group[0]["particle_steps_per_simulated_s"])
    out = []
    for case, tangential in dict.fromkeys((k[0], k[1]) for k in settings):
        mine = {k: g for k, g in settings.items() if k[:2] == (case, tangential)}
        ok = [(price(g), k, g) for k, g in mine.items() if k[6] != "reference"
              and all(within_limit(r, limit) for r in g)]
        refs = [(price(g), k, g) for k, g in mine.items() if k[6] == "reference"]
        if not ok and not refs:
            continue
        _, key, group = min(ok or refs, key=lambda t: t[0])
        worst = max(group, key=lambda r: max(abs(r["ci_low"]), abs(r["ci_high"])))
        out.append(dict(case=case, tangential=tangential, engine=key[2], integrator=key[3], normal_stiffness=key[4],
                        steps_per_collision=key[5], tag=key[7], within="yes" if ok else "reference only",
                        limit_percent=limit, worst_quantity=worst["quantity"], worst_error_percent=worst["error_percent"],
                        worst_ci_low=worst["ci_low"], worst_ci_high=worst["ci_high"], candidates=len(mine) - len(refs),
                        qualifying=len(ok), cost_h_per_simulated_s=group[0].get(cost, math.nan),
                        wall_h_per_simulated_s=group[0]["wall_s_per_simulated_s"] / 3600.0,
                        particles=group[0]["particles"]))
    return out


def ladder_rows(reference: dict, runs: list[dict], level: float = LEVEL) -> list[dict]:
    """Fig. 10's table: one row per tag of exit statistics (the reference first), its replicas pooled, each against
    the reference of its own friction model (the runs at `reference`'s k_n and N; Numba's, the paper's law): the
    value, its se, the error and its se (the columns soft-errors.csv has always had) and the `level` interval."""
    rows = softening_rows([reference, *runs], resolved=_setting(reference["info"]), level=level)
    first = parse_name_tag(reference["run"])
    out: dict[tuple[str, str], dict] = {}
    for r in rows:
        key = (r["case"], r["tag"])
        if key not in out:
            group = [s for s in [reference, *runs] if parse_name_tag(s["run"]) == key]
            i = group[0]["info"]
            out[key] = dict(run=group[0]["run"], reference=r["role"] == "reference" and key == first, tag=r["tag"],
                            engine=r["engine"], tangential=r["tangential"], integrator=r["integrator"],
                            judged_against=r["reference"],
                            replicas=r["replicas"], k_n=r["normal_stiffness"], N=r["steps_per_collision"],
                            angle=i.get("angle"), free_particles=i.get("free_particles"), steps=i.get("steps"),
                            dt=i.get("dt"), run_seconds=float(np.mean([float(s["info"].get("run_seconds") or np.nan)
                                                                       for s in group])),
                            compile_seconds=i.get("compile_seconds"), particle_steps_per_s=i.get("particle_steps_per_s"),
                            settled_at_rest=all(bool(s["info"].get("settled_at_rest", True)) for s in group),
                            settled_max_speed=max(float(s["info"].get("settled_max_speed") or 0.0) for s in group),
                            model_reference=r["role"] == "reference",
                            # the bed's surface over the replicas (mean, lowest frame); none from exit statistics
                            # made before the surface was their measure (their bed_height: the bead tops' quantile)
                            bed_height=_finite_mean([s["info"].get("bed_height") for s in group
                                                     if s["info"].get("bed_measure") == "surface"]),
                            bed_low=min([float(s["info"]["bed_low"]) for s in group
                                         if s["info"].get("bed_measure") == "surface"
                                         and np.isfinite(float(s["info"].get("bed_low", np.nan)))], default=math.nan))
        q = r["quantity"]
        out[key].update({q: r["value"], f"{q}_se": r["value_se"], f"{q}_error": r["error_percent"],
                         f"{q}_error_se": r["error_se"],
                         f"{q}_error_lo": r["ci_low"], f"{q}_error_hi": r["ci_high"]})
    return sorted(out.values(), key=lambda row: not row["reference"])


def _finite_mean(values) -> float:
    finite = [float(v) for v in values if v is not None and np.isfinite(float(v))]
    return float(np.mean(finite)) if finite else math.nan


def parse_name_tag(run: str) -> tuple[str, str]:
    from granval.matrix import parse_name
    case, _, tag = parse_name(run)
    return case, tag
