"""Honest noise of one run: each Appendix A quantity with its Flyvbjerg-Petersen error and degrees of freedom.

The six quantities the comparisons judge (their names are an interface: agreement.csv's `quantity` column):
  mass_flow_rate   m-dot through the slit plane, kg/s (scalar)
  v_mean, u_mean   <v>, <u> per 1.5 D bin across the channel, m/s
  v_fluct, u_fluct v', u' (standard deviations of the 30 fps displacement velocities) per bin, m/s
  beta             solid volume fraction per bin
Each comes as a `blocks.Blocking` over the bins (value, se, dof, block length, n_eff, plateau): the per-sample
sums of `profiles.bin_sums` (one row per 30 fps frame pair, or per frame for beta) and the per-interval mass through
the slit are cut into blocks of doubling length until the Lee et al. criterion finds the plateau (blocks.py).
Bins with fewer than MIN_SAMPLES velocity samples carry NaN for the velocity quantities.

`exit_estimates` takes m-dot, <v> and beta the same way in a second window, just below the hopper exit
(`exit_window`: across the slit, 2 D high below the [statistics] slit plane): Section 4.3's soft-particle errors
(Fig. 10).
"""
from __future__ import annotations

import numpy as np

from granval.comparison.blocks import Blocking, blocking
from granval.comparison.flow import downward_crossings
from granval.comparison.profiles import (CHANNEL_BIN_WIDTH, MIN_SAMPLES, _centred_edges, _extent, bin_sums,
                                         mean_diameter)
from granval.trajectory import Trajectory

QUANTITIES = ("mass_flow_rate", "v_mean", "u_mean", "v_fluct", "u_fluct", "beta")
PROFILE_QUANTITIES = QUANTITIES[1:]


def _mean(name, w0):
    def statistic(s):
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(s["count"] > 0, s[name] / s["count"] + w0, np.nan)
    return statistic


def _fluct(name):
    def statistic(s):
        c, s1, s2 = s["count"], s[name], s[name + name[-1]]
        with np.errstate(invalid="ignore", divide="ignore"):
            var = np.where(c > 1, (s2 - s1 ** 2 / c) / (c - 1), np.nan)
        return np.sqrt(np.maximum(var, 0.0))
    return statistic


def channel_estimates(traj: Trajectory, *, y_window: tuple[float, float], t_start: float, slit_y: float | None,
                      x_range: tuple[float, float] | None = None, depth: float | None = None,
                      min_samples: int = MIN_SAMPLES) -> tuple[dict[str, Blocking], np.ndarray]:
    """{quantity: Blocking} of one channel run and the bins' x/W (the profile's bins, Section 3.3)."""
    d = mean_diameter(traj)
    x_lo, x_hi = x_range if x_range is not None else _extent(traj, 0)
    x_edges = _centred_edges(x_lo, x_hi, CHANNEL_BIN_WIDTH * d)
    y_edges = np.array(y_window, float)
    s = bin_sums(traj, x_edges, y_edges, depth, t_start)
    velocity = dict(count=s.count, su=s.su, suu=s.suu, sv=s.sv, svv=s.svv)
    few = s.count.sum(axis=0) < min_samples
    out = {}
    for quantity, statistic in (("v_mean", _mean("sv", s.v0)), ("u_mean", _mean("su", s.u0)),
                                ("v_fluct", _fluct("sv")), ("u_fluct", _fluct("su"))):
        b = blocking(velocity, statistic)
        out[quantity] = _masked(b, few)
    out["beta"] = blocking(dict(volume=s.volume, frames=np.ones(len(s.volume))),
                           lambda t: t["volume"] / t["frames"][:, None] / s.bin_volume)
    if slit_y is not None:
        mass, dt = slit_series(traj, slit_y, t_start)
        out["mass_flow_rate"] = blocking(dict(mass=mass, time=dt), lambda t: t["mass"] / t["time"])
    centre, half = 0.5 * (x_edges[0] + x_edges[-1]), 0.5 * (x_edges[-1] - x_edges[0])
    x_over_w = (0.5 * (x_edges[:-1] + x_edges[1:]) - centre) / half
    return out, x_over_w


EXIT_HEIGHT = 2.0           # the exit window's default height below the slit, in mean diameters D
EXIT_QUANTITIES = ("mass_flow_rate", "v_mean", "beta")


def exit_window(scene, slit_y: float, diameter: float) -> tuple[tuple[float, float], tuple[float, float]]:
    """(x range, y window) just below the hopper exit: across the slit (|x| < slit / 2, the plates are centred
    on x = 0) and from EXIT_HEIGHT diameters below the slit plane ([statistics] slit_y) up to it."""
    if scene.hopper is None:
        raise ValueError("the scene has no [hopper]: no exit to take statistics below")
    return (-0.5 * scene.hopper.slit, 0.5 * scene.hopper.slit), (slit_y - EXIT_HEIGHT * diameter, slit_y)


def exit_estimates(traj: Trajectory, *, x_range: tuple[float, float], y_window: tuple[float, float], t_start: float,
                   slit_y: float, depth: float | None = None, frame_rate: float | None = None) -> dict[str, Blocking]:
    """{quantity: Blocking} in one window below the hopper exit (Section 4.3, Fig. 10): m-dot through the slit
    plane, <v> of the displacement velocities (every stored frame unless `frame_rate`) of the beads in the window,
    and their volume fraction beta; the same blocked sums as `channel_estimates`, on a second window."""
    from granval.comparison.velocities import output_interval
    rate = frame_rate if frame_rate is not None else 1.0 / output_interval(traj.time)
    s = bin_sums(traj, np.array(x_range, float), np.array(y_window, float), depth, t_start, rate)
    out = {"v_mean": _masked(blocking(dict(count=s.count, sv=s.sv), _mean("sv", s.v0)),
                             s.count.sum(axis=0) < MIN_SAMPLES),
           "beta": blocking(dict(volume=s.volume, frames=np.ones(len(s.volume))),
                            lambda t: t["volume"] / t["frames"][:, None] / s.bin_volume)}
    mass, dt = slit_series(traj, slit_y, t_start)
    out["mass_flow_rate"] = blocking(dict(mass=mass, time=dt), lambda t: t["mass"] / t["time"])
    return {q: out[q] for q in EXIT_QUANTITIES}


def slit_series(traj: Trajectory, y_plane: float, t_start: float) -> tuple[np.ndarray, np.ndarray]:
    """Net mass passing down through y = y_plane, and the time, per stored interval from t_start on."""
    tol = 1e-9 * (traj.time[-1] - traj.time[0])
    window = traj.time[:-1] >= t_start - tol
    return downward_crossings(traj, y_plane)[window] @ traj.mass, np.diff(traj.time)[window]


def _masked(b: Blocking, few: np.ndarray) -> Blocking:
    nan = np.where(few, np.nan, 1.0)
    return Blocking(value=b.value * nan, se=b.se * nan, dof=np.where(few, 0, b.dof), block_length=b.block_length,
                    n_eff=b.n_eff * nan, plateau=b.plateau & ~few)


def to_json(estimates: dict[str, Blocking], x_over_w: np.ndarray) -> dict:
    """The estimates as plain lists (NaN kept), for the per-run statistics file."""
    out = {"x_over_W": [float(x) for x in x_over_w]}
    for quantity, b in estimates.items():
        out[quantity] = {field: np.atleast_1d(getattr(b, field)).tolist()
                         for field in ("value", "se", "dof", "block_length", "n_eff", "plateau")}
    return out
