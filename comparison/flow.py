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


def mass_flow_history(traj: Trajectory, y_plane: float, *, window: float, bed_quantile: float = 1.0) -> pd.DataFrame:
    """Mass flow rate in consecutive time windows, with the bed height above the plane (Section 3.2, draining hopper).

    Columns: time (window centre, s), mass_flow_rate (kg/s), bed_height (m). The bed height of a frame is the top
    (centre + radius) of the free particles still above the plane, taken at `bed_quantile` (1.0: the highest; use
    e.g. 0.99 to ignore a few particles thrown above the bed), averaged over the window's frames; NaN once the bed
    is empty.
    """
    per_window = max(1, int(round(window / output_interval(traj.time))))
    mass = mass_crossing(traj, y_plane)
    free = ~traj.fixed
    tops = traj.position[:, free, 1] + traj.radius[free]
    above = traj.position[:, free, 1] >= y_plane
    height = np.array([np.quantile(tops[k][above[k]], bed_quantile) - y_plane if above[k].any() else np.nan
                       for k in range(len(traj.time))])
    rows = []
    for start in range(0, len(mass) - per_window + 1, per_window):
        stop = start + per_window
        rows.append(dict(time=0.5 * (traj.time[start] + traj.time[stop]),
                         mass_flow_rate=mass[start:stop].sum() / (traj.time[stop] - traj.time[start]),
                         bed_height=np.nanmean(height[start:stop + 1]) if np.isfinite(height[start:stop + 1]).any()
                         else np.nan))
    return pd.DataFrame(rows, columns=["time", "mass_flow_rate", "bed_height"])
