"""Bin statistics of the flow: mean and fluctuation velocities and solid volume fraction per bin (Sections 3.3, 4.1).

A particle is in a bin if its centre is (Section 3.3). Velocities are the 30 fps displacement velocities of
`velocities.py`, pooled over every particle that passes through the bin during the averaging window:
<u>, <v> are their means and u', v' their standard deviations. The volume fraction beta of a bin is the total volume
of the spheres whose centres lie in it divided by the bin volume, averaged over the 30 fps frames (Section 4.1).

Two layouts:
- channel (Section 3.3): bins 1.5 D wide across x, one row, inside a y window [y_lo, y_hi] away from the hopper;
- curtain (Section 4.1): a grid of bins 2 D wide (x) by 10 D high (y).
D is the mean diameter of the free particles. Across x the bins are laid symmetrically about the centre line so the
profile can be mirrored; where the width is not a whole number of bins the two outermost bins are cut at the walls
(their x and volume are those of the part inside). In y the curtain grid starts at the top of its range (the slit, in
Fig. 5's frame where y = 0 is the slit) and the lowest row is cut.

Uncertainties come from block averaging (`blocks.py`): the window is cut into blocks of consecutive frame pairs, each
statistic is computed per block, and its error is the standard error of the block values. Velocity statistics of a
bin with fewer than `min_samples` (10) samples are masked as NaN; beta is kept (an empty bin has beta = 0).

Columns of the DataFrame (one row per bin, SI units):
  ix, iy            bin indices along x and y
  x, x_lo, x_hi     bin centre and edges, m;   x_over_W  (x - centre line) / W, W the half width
  y, y_lo, y_hi     the same along y, m
  n                 velocity samples in the bin
  u_mean, v_mean    <u>, <v>, m/s               (+ _err: block standard error)
  u_std, v_std      u', v' (standard deviations), m/s   (+ _err)
  beta              time-averaged solid volume fraction (+ beta_err)
The DataFrame's attrs hold D, W, x_centre, depth, stride, interval, n_blocks and t_start.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from granval.comparison.blocks import DEFAULT_BLOCKS, block_index, standard_error_of_blocks
from granval.comparison.velocities import PAPER_FRAME_RATE, displacement_velocities
from granval.integrity import written_whole
from granval.trajectory import Trajectory

MIN_SAMPLES = 10            # fewer velocity samples than this: the bin's velocity statistics are masked
CHANNEL_BIN_WIDTH = 1.5     # in D (Section 3.3: 0.5 D oscillates with the wall layering, 1.5 D is smooth)
CURTAIN_BIN_SIZE = (2.0, 10.0)   # in D, x by y (Section 4.1)

COLUMNS = ["ix", "iy", "x", "x_lo", "x_hi", "x_over_W", "y", "y_lo", "y_hi", "n",
           "u_mean", "u_mean_err", "v_mean", "v_mean_err", "u_std", "u_std_err", "v_std", "v_std_err",
           "beta", "beta_err"]


def mean_diameter(traj: Trajectory) -> float:
    """D: mean diameter of the free particles (fixed wall particles excluded)."""
    free = ~traj.fixed
    if not free.any():
        raise ValueError("the trajectory has no free particles")
    return float(2.0 * traj.radius[free].mean())


def channel_profile(traj: Trajectory, *, y_window: tuple[float, float] | None = None,
                    bin_width_diameters: float = CHANNEL_BIN_WIDTH, x_range: tuple[float, float] | None = None,
                    depth: float | None = None, t_start: float = 0.0, n_blocks: int = DEFAULT_BLOCKS,
                    min_samples: int = MIN_SAMPLES, frame_rate: float = PAPER_FRAME_RATE) -> pd.DataFrame:
    """Profiles across the channel (Section 3.3): one row of bins `bin_width_diameters` D wide in [y_lo, y_hi].

    x_range is the channel between its walls (default: the box along x, else the particles' extent padded by their
    largest radius); y_window defaults to the same along y; depth is the domain depth along z (default: the box).
    """
    d = mean_diameter(traj)
    x_lo, x_hi = x_range if x_range is not None else _extent(traj, 0)
    y_lo, y_hi = y_window if y_window is not None else _extent(traj, 1)
    x_edges = _centred_edges(x_lo, x_hi, bin_width_diameters * d)
    y_edges = np.array([y_lo, y_hi], float)
    return _profile(traj, x_edges, y_edges, depth, d, t_start, n_blocks, min_samples, frame_rate)


def curtain_profile(traj: Trajectory, *, bin_size_diameters: tuple[float, float] = CURTAIN_BIN_SIZE,
                    x_range: tuple[float, float] | None = None, y_range: tuple[float, float] | None = None,
                    depth: float | None = None, t_start: float = 0.0, n_blocks: int = DEFAULT_BLOCKS,
                    min_samples: int = MIN_SAMPLES, frame_rate: float = PAPER_FRAME_RATE) -> pd.DataFrame:
    """Profiles on a grid of 2 D x 10 D bins (Section 4.1); rows run from the top of y_range downwards."""
    d = mean_diameter(traj)
    x_lo, x_hi = x_range if x_range is not None else _extent(traj, 0)
    y_lo, y_hi = y_range if y_range is not None else _extent(traj, 1)
    x_edges = _centred_edges(x_lo, x_hi, bin_size_diameters[0] * d)
    y_edges = _edges_from_top(y_lo, y_hi, bin_size_diameters[1] * d)
    return _profile(traj, x_edges, y_edges, depth, d, t_start, n_blocks, min_samples, frame_rate)


def profile_path(run: str | Path) -> Path:
    """Where a run's profile CSV goes by default: next to the run, RUN.profiles.csv."""
    run = Path(run)
    return run.with_name(run.stem + ".profiles.csv")


def write_profile(profile: pd.DataFrame, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with written_whole(path) as partial:
        profile.to_csv(partial, index=False, float_format="%.9g")
    return path


# --- bins -----------------------------------------------------------------------------------------


def _extent(traj: Trajectory, axis: int) -> tuple[float, float]:
    """The domain along an axis: the box if it has one there, else the free particles' extent padded by a radius."""
    lo, hi = float(traj.box_lo[axis]), float(traj.box_hi[axis])
    if hi > lo:
        return lo, hi
    free = ~traj.fixed
    centres = traj.position[:, free, axis]
    pad = float(traj.radius[free].max())
    return float(centres.min()) - pad, float(centres.max()) + pad


def _centred_edges(lo: float, hi: float, width: float) -> np.ndarray:
    """Bin edges `width` apart laid symmetrically about (lo+hi)/2, covering [lo, hi]; the outer two cut at lo, hi."""
    if not hi > lo:
        raise ValueError(f"empty range [{lo:g}, {hi:g}] m for the bins")
    count = int(np.ceil((hi - lo) / width - 1e-9))
    edges = 0.5 * (lo + hi) + width * (np.arange(count + 1) - 0.5 * count)
    return np.clip(edges, lo, hi)


def _edges_from_top(lo: float, hi: float, height: float) -> np.ndarray:
    """Bin edges `height` apart down from hi, covering [lo, hi]; the lowest bin cut at lo. Ascending."""
    if not hi > lo:
        raise ValueError(f"empty range [{lo:g}, {hi:g}] m for the bins")
    count = int(np.ceil((hi - lo) / height - 1e-9))
    return np.clip(hi - height * np.arange(count, -1, -1), lo, hi)


def _bin_of(x: np.ndarray, y: np.ndarray, x_edges: np.ndarray, y_edges: np.ndarray) -> np.ndarray:
    """Flat bin number iy * nx + ix of each centre, or -1 outside the grid (edges: [lo, hi) per bin)."""
    nx = len(x_edges) - 1
    ix = np.searchsorted(x_edges, x, side="right") - 1
    iy = np.searchsorted(y_edges, y, side="right") - 1
    inside = (ix >= 0) & (ix < nx) & (iy >= 0) & (iy < len(y_edges) - 1)
    return np.where(inside, iy * nx + ix, -1)


def _depth(traj: Trajectory, depth: float | None) -> float:
    if depth is not None:
        return float(depth)
    z = float(traj.box_hi[2] - traj.box_lo[2])
    if z <= 0:
        raise ValueError("the trajectory has no box along z: give the domain depth (depth=..., --depth) for beta")
    return z


# --- statistics -----------------------------------------------------------------------------------


@dataclass(frozen=True)
class BinSums:
    """Additive per-sample sums of the bin statistics, before any averaging (what block averaging cuts into blocks).

    Velocity sums, one row per 30 fps frame pair (M pairs, nbins bins): count, and sums of (u - u0), (u - u0)^2,
    (v - v0), (v - v0)^2 about the global means u0, v0 (so that variances do not cancel badly). Volume, one row per
    30 fps frame (M + 1): the sphere volume whose centres lie in each bin. bin_volume: (nbins,) in m^3.
    """
    count: np.ndarray
    su: np.ndarray
    suu: np.ndarray
    sv: np.ndarray
    svv: np.ndarray
    u0: float
    v0: float
    volume: np.ndarray
    bin_volume: np.ndarray
    stride: int
    interval: float


def bin_sums(traj, x_edges, y_edges, depth, t_start, frame_rate=PAPER_FRAME_RATE) -> BinSums:
    """Per frame pair and per frame sums of the samples in each bin (bins as _bin_of numbers them)."""
    samples = displacement_velocities(traj, frame_rate=frame_rate, t_start=t_start)
    nbins = (len(x_edges) - 1) * (len(y_edges) - 1)
    pairs = len(samples.time)
    where = _bin_of(samples.position[..., 0], samples.position[..., 1], x_edges, y_edges)   # (M, n)
    keep = where >= 0
    slot = (np.arange(pairs)[:, None] * nbins + where)[keep]
    u, v = samples.velocity[..., 0][keep], samples.velocity[..., 1][keep]
    u0, v0 = (float(u.mean()), float(v.mean())) if len(u) else (0.0, 0.0)

    def sums(w):
        return np.bincount(slot, weights=w, minlength=pairs * nbins).reshape(pairs, nbins)

    # Volume fraction on the 30 fps frames themselves (Section 4.1).
    position = traj.position[samples.frames][:, samples.particles]
    sphere = (4.0 / 3.0) * np.pi * traj.radius[samples.particles] ** 3
    frame_bins = _bin_of(position[..., 0], position[..., 1], x_edges, y_edges)
    volume = np.zeros((len(samples.frames), nbins))
    for k in range(len(samples.frames)):
        inside = frame_bins[k] >= 0
        volume[k] = np.bincount(frame_bins[k][inside], weights=sphere[inside], minlength=nbins)
    bin_volume = (np.diff(x_edges)[None, :] * np.diff(y_edges)[:, None]).ravel() * _depth(traj, depth)
    return BinSums(count=sums(None), su=sums(u - u0), suu=sums((u - u0) ** 2), sv=sums(v - v0), svv=sums((v - v0) ** 2),
                   u0=u0, v0=v0, volume=volume, bin_volume=bin_volume, stride=samples.stride,
                   interval=samples.interval)


def _profile(traj, x_edges, y_edges, depth, d, t_start, n_blocks, min_samples, frame_rate) -> pd.DataFrame:
    s = bin_sums(traj, x_edges, y_edges, depth, t_start, frame_rate)
    nx, ny = len(x_edges) - 1, len(y_edges) - 1
    pairs = len(s.count)
    blocks = block_index(pairs, n_blocks)

    def per_block(w):
        return np.array([w[blocks == b].sum(axis=0) for b in range(n_blocks)])

    count = per_block(s.count)
    stats = {}
    for name, s1, s2, w0 in (("u", s.su, s.suu, s.u0), ("v", s.sv, s.svv, s.v0)):
        s1, s2 = per_block(s1), per_block(s2)
        block_mean, block_std = _mean_std(count, s1, s2)
        mean, std = _mean_std(count.sum(0), s1.sum(0), s2.sum(0))
        stats[f"{name}_mean"] = mean + w0
        stats[f"{name}_mean_err"] = standard_error_of_blocks(block_mean)
        stats[f"{name}_std"] = std
        stats[f"{name}_std_err"] = standard_error_of_blocks(block_std)
    n = count.sum(0).astype(np.int64)
    for key in stats:
        stats[key] = np.where(n >= min_samples, stats[key], np.nan)

    # beta blocked like the velocities (frame k joins pair k; the last frame the last pair)
    beta = s.volume / s.bin_volume
    frame_blocks = np.minimum(np.arange(len(beta)), pairs - 1)
    block_beta = np.array([beta[blocks[frame_blocks] == b].mean(axis=0) for b in range(n_blocks)])

    ix, iy = np.tile(np.arange(nx), ny), np.repeat(np.arange(ny), nx)
    x_centre, half_width = 0.5 * (x_edges[0] + x_edges[-1]), 0.5 * (x_edges[-1] - x_edges[0])
    x = 0.5 * (x_edges[ix] + x_edges[ix + 1])
    table = pd.DataFrame(dict(
        ix=ix, iy=iy, x=x, x_lo=x_edges[ix], x_hi=x_edges[ix + 1], x_over_W=(x - x_centre) / half_width,
        y=0.5 * (y_edges[iy] + y_edges[iy + 1]), y_lo=y_edges[iy], y_hi=y_edges[iy + 1], n=n, **stats,
        beta=beta.mean(axis=0), beta_err=standard_error_of_blocks(block_beta)))[COLUMNS]
    table.attrs.update(D=d, W=half_width, x_centre=x_centre, depth=_depth(traj, depth),
                       stride=s.stride, interval=s.interval, n_blocks=n_blocks, t_start=t_start)
    return table


def _mean_std(count, s1, s2):
    """Mean and sample standard deviation (ddof = 1) from count, sum and sum of squares; NaN where undefined."""
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(count > 0, s1 / count, np.nan)
        var = np.where(count > 1, (s2 - count * mean ** 2) / (count - 1), np.nan)
    return mean, np.sqrt(np.maximum(var, 0.0))
