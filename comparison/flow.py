"""Mass flow rate through a horizontal plane, e.g. the slit (Section 3.2: m-dot, calibrated against the experiment).

Crossings are counted between consecutive stored frames on UNWRAPPED y. In a box periodic along y the plane y = y_p
has an image y_p + j L_y for every j; a particle's level floor((y - y_p) / L_y) drops by one each time it passes down
through any image. Counting level changes therefore counts a recycled particle once per passage: the jump from
the bottom to the top of the box in wrapped coordinates is not a crossing (it would cancel the real one if wrapped
positions were used), and the second passage of the slit after re-entry is counted (once).

The rate is NET downward: a particle passing down counts +m, back up -m, so jitter across the plane adds nothing.
Its uncertainty comes from block averaging the rate over consecutive time blocks (`blocks.py`).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from granval.comparison.blocks import DEFAULT_BLOCKS, block_index, standard_error_of_blocks
from granval.comparison.surface import draining_surface
from granval.comparison.velocities import output_interval
from granval.trajectory import Trajectory


@dataclass(frozen=True)
class FlowRate:
    """Mass flow rate m-dot (kg/s) through a plane with its block-averaging standard error."""
    rate: float
    err: float
    mass: float          # net mass that passed down in the window, kg
    duration: float      # length of the window, s
    crossings: int       # net number of downward passages


def downward_crossings(traj: Trajectory, y_plane: float) -> np.ndarray:
    """(F-1, n) net downward passages of each particle through y = y_plane (and its periodic images) per interval."""
    y = traj.unwrapped_position[..., 1]
    if traj.periodic[1]:
        level = np.floor((y - y_plane) / (traj.box_hi[1] - traj.box_lo[1]))
    else:
        level = (y >= y_plane).astype(float)
    passes = (level[:-1] - level[1:]).astype(np.int64)
    passes[:, traj.fixed] = 0
    return passes


def mass_crossing(traj: Trajectory, y_plane: float) -> np.ndarray:
    """(F-1,) net mass passing down through the plane in each stored interval, kg."""
    return downward_crossings(traj, y_plane) @ traj.mass


def mass_flow_rate(traj: Trajectory, y_plane: float, *, t_start: float = 0.0, t_end: float | None = None,
                   n_blocks: int = DEFAULT_BLOCKS) -> FlowRate:
    """Steady mass flow rate through y = y_plane over the stored intervals within [t_start, t_end]."""
    output_interval(traj.time)   # raises on unevenly spaced frames, whose intervals would weigh unequally
    end = np.inf if t_end is None else t_end
    tol = 1e-9 * (traj.time[-1] - traj.time[0])
    window = (traj.time[:-1] >= t_start - tol) & (traj.time[1:] <= end + tol)
    passes = downward_crossings(traj, y_plane)[window]
    mass = passes @ traj.mass
    dt = np.diff(traj.time)[window]
    blocks = block_index(len(mass), n_blocks)
    block_rate = np.array([mass[blocks == b].sum() / dt[blocks == b].sum() for b in range(n_blocks)])
    return FlowRate(rate=float(mass.sum() / dt.sum()), err=float(standard_error_of_blocks(block_rate)),
                    mass=float(mass.sum()), duration=float(dt.sum()), crossings=int(passes.sum()))


def mass_flow_history(traj: Trajectory, y_plane: float, *, window: float, cross_section: float,
                      floor: float | None = None, bed_quantile: float = 0.99) -> pd.DataFrame:
    """Mass flow rate in consecutive time windows, with the bed height above the plane (Section 3.2, draining hopper).

    Columns: time (window centre, s), mass_flow_rate (kg/s), bed_height (m): the bed's surface, where the volume
    fraction of 1 D layers across the channel (`cross_section`, m^2) from `floor` (the hopper plates' top; the plane
    without one) falls below half its bulk (comparison/surface.py `draining_surface`, the rule the flowing bed's
    surface is measured by), averaged over the window's frames, NaN where a frame's surface is below `floor`;
    bed_top (m): the tops (centre + radius) of the free particles above the plane at `bed_quantile` (0.99 ignores
    a few thrown above the bed), averaged, NaN once the bed is empty. The top stands a few D above the surface.
    """
    per_window = max(1, int(round(window / output_interval(traj.time))))
    mass = mass_crossing(traj, y_plane)
    free = ~traj.fixed
    y = traj.position[:, free, 1]
    tops = y + traj.radius[free]
    above = y >= y_plane
    top = np.array([np.quantile(tops[k][above[k]], bed_quantile) - y_plane if above[k].any() else np.nan
                    for k in range(len(traj.time))])
    surface, _ = draining_surface(y, 4.0 / 3.0 * np.pi * traj.radius[free] ** 3,
                                  diameter=float(2.0 * traj.radius[free].mean()), cross_section=cross_section,
                                  floor=y_plane if floor is None else floor)
    surface = surface - y_plane
    rows = []
    for start in range(0, len(mass) - per_window + 1, per_window):
        stop = start + per_window
        frames = slice(start, stop + 1)
        rows.append(dict(time=0.5 * (traj.time[start] + traj.time[stop]),
                         mass_flow_rate=mass[start:stop].sum() / (traj.time[stop] - traj.time[start]),
                         bed_height=surface[frames].mean() if np.isfinite(surface[frames]).all() else np.nan,
                         bed_top=np.nanmean(top[frames]) if np.isfinite(top[frames]).any() else np.nan))
    return pd.DataFrame(rows, columns=["time", "mass_flow_rate", "bed_height", "bed_top"])
