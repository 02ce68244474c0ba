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
- `kn_row`: Fig. 9's row of a curtain run (the one holding y = -38.1 mm, else the lowest the domain has).
"""
from __future__ import annotations

import math

import numpy as np

from granval.comparison.noise import EXIT_QUANTITIES, exit_estimates, exit_window
from granval.comparison.profiles import mean_diameter
from granval.comparison.runstats import _plain

MIDPOINT = -0.0381          # m below the slit: the curtain's midpoint, where Fig. 9 is taken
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
                angle=scene.hopper.angle, duration=scene.time.duration, free_particles=int((~traj.fixed).sum()),
                preset=str(_plain(attrs.get("preset", "")) or ""), diameter=d)
    return dict(info=info, window=dict(x_range=list(x_range), y_window=list(y_window), slit_y=slit_y,
                                       t_start=s.t_start, depth=s.depth),
                exit={q: dict(value=float(b.value.ravel()[0]), se=float(b.se.ravel()[0]), dof=int(b.dof.ravel()[0]),
                              plateau=bool(b.plateau.ravel()[0])) for q, b in estimates.items()})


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
    """The row of a curtain run's statistics at the midpoint y = -38.1 mm (True), else its lowest row (False)."""
    rows, slit = stats["rows"], stats["setting"]["slit_y"]
    y = slit + MIDPOINT
    for k in range(len(rows["iy"])):
        if rows["y_lo"][k] - 1e-12 <= y <= rows["y_hi"][k] + 1e-12:
            return {key: rows[key][k] for key in rows}, True
    return {key: rows[key][-1] for key in rows}, False
