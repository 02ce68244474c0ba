"""The bed's surface and the speed beads land on it with (Section 2.5: the drag zone slows the re-entering beads
"before impacting the top of the bed"; Section 3.2: the bed stays above the critical height H_c).

Per stored frame from the statistics' start, the free beads' solid volume fraction in horizontal layers `LAYER` D
thick across the whole channel (the box in x and z, as the profiles' beta). The bed's surface is where that
fraction, going up from the statistics window's bottom, first falls below half its bulk value (the time-averaged
fraction of the window's densest layer), interpolated between layer centres; the beads above it are the rain from the drag zone,
which is dilute (its fraction is about the plug speed over the rain's speed times the bed's).

The arrival speed is the mean downward speed of the beads whose centres lie `ARRIVAL_LAYER` (2-4) D above the
surface and move down: the rain just before it lands. Given the drag zone's lower edge, the layers stop there: the
beads the zone holds move at its terminal velocity and, where it is about the bed's own speed, are nearly as dense
as the bed. A frame whose fraction stays above half the bulk up to the zone has the bed meet the zone (the surface
is the zone's edge), and its beads arrive with the speed of the 2 D just below the edge: they leave the zone into
the bed. It reads the stored velocities, not 30 fps displacements (a bead at 1 m/s
falls 11 D between two 30 fps frames). Its error is the block standard error over consecutive frames.

A draining bed (`granval drain`, comparison/drain.py) is measured by the same rule (`draining_surface`): layers
across the channel from the hopper plates' top, the bulk from the frames that still hold a bed there. So the
critical height H_c and the flowing bed it is set beside are one height, the surface; the bead tops stand a few D
higher (the surface's layer, half full, lies below the top beads).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from granval.comparison.blocks import block_index, blocks_for, standard_error_of_blocks

LAYER = 1.0                 # D: layer thickness of the fraction profile along y
HALF = 0.5                  # the surface: the fraction falls below HALF x its bulk value
ARRIVAL_LAYER = (2.0, 4.0)  # D above the surface: past the bed's top beads (their fraction falls to the rain's
                            # about 2 D above the half-fraction height), below where the rain still falls freely


def layer_fractions(y: np.ndarray, volume: np.ndarray, edges: np.ndarray, layer_volume: float) -> np.ndarray:
    """(F, L) solid volume fraction per layer [edges[i], edges[i+1]) of centres y (F, n) with sphere volumes (n,)."""
    y = np.asarray(y, float)
    layers = len(edges) - 1
    fractions = np.empty((len(y), layers))
    for k, frame in enumerate(y):
        i = np.searchsorted(edges, frame, side="right") - 1
        inside = (i >= 0) & (i < layers)
        fractions[k] = np.bincount(i[inside], weights=volume[inside], minlength=layers) / layer_volume
    return fractions


def surface_heights(fractions: np.ndarray, centres: np.ndarray, bulk: float, start: int = 0) -> np.ndarray:
    """(F,) height where each frame's fraction first falls below HALF * bulk going up from layer `start`, linearly
    interpolated between the two layer centres around the crossing; NaN where it never does."""
    level = HALF * bulk
    out = np.full(len(fractions), np.nan)
    for k, f in enumerate(np.asarray(fractions, float)):
        below = np.flatnonzero(f[start:] < level)
        if not len(below):
            continue
        i = start + int(below[0])
        if i == 0 or f[i - 1] == f[i]:
            out[k] = centres[i]
            continue
        w = (f[i - 1] - level) / (f[i - 1] - f[i])
        out[k] = centres[i - 1] + w * (centres[i] - centres[i - 1])
    return out


def held_bulk(fractions: np.ndarray) -> float:
    """The bulk fraction of a bed that empties its layers (a drain, a curtain's hopper): the densest layer of the
    profile averaged over the frames whose lowest layer holds the bed (at least HALF of a first estimate from all
    frames); the frames that hold none would dilute it."""
    fractions = np.asarray(fractions, float)
    bulk = float(fractions.mean(axis=0).max()) if fractions.size else np.nan
    if bulk > 0:
        held = fractions[:, 0] >= HALF * bulk
        bulk = float(fractions[held].mean(axis=0).max()) if held.any() else bulk
    return bulk


def draining_surface(y: np.ndarray, volume: np.ndarray, *, diameter: float, cross_section: float,
                     floor: float) -> tuple[np.ndarray, float]:
    """((F,) surface heights (absolute y, m), bulk fraction) of a draining bed in frames y (F, n) of the free beads'
    centres: `bed_surface`'s rule in a drain, which has no rain and no drag zone. Layers LAYER D thick across the
    channel (`cross_section`) from `floor` (the hopper plates' top: below it the section narrows) to above the
    highest bead; per frame the height where the fraction, going up, first falls below HALF the bulk
    (`held_bulk`: the bed falls through the layers). NaN where the lowest layer holds less than half the bulk: the
    surface is below `floor`."""
    y = np.asarray(y, float)
    thickness = LAYER * diameter
    top = float(np.max(y)) + 2.0 * thickness if y.size else floor
    edges = floor + thickness * np.arange(max(1, int(np.ceil((top - floor) / thickness))) + 1)
    centres = 0.5 * (edges[:-1] + edges[1:])
    fractions = layer_fractions(y, np.asarray(volume, float), edges, thickness * cross_section)
    bulk = held_bulk(fractions)
    if not bulk > 0:
        return np.full(len(y), np.nan), bulk
    heights = surface_heights(fractions, centres, bulk)
    return np.where(fractions[:, 0] >= HALF * bulk, heights, np.nan), bulk


def arrival_sums(y: np.ndarray, vy: np.ndarray, surface: np.ndarray, lo: float, hi: float,
                 ceiling: float | None = None):
    """Per frame (count, sum of downward speeds) of the beads with centres in [surface + lo, surface + hi) moving
    down (vy < 0), the layer held below `ceiling` (shifted down to end there, its thickness kept); frames without a
    surface count none."""
    y, vy = np.asarray(y, float), np.asarray(vy, float)
    s = np.asarray(surface, float)[:, None]
    bottom, top = s + lo, s + hi
    if ceiling is not None:
        shift = np.maximum(top - ceiling, 0.0)
        bottom, top = bottom - shift, top - shift
    with np.errstate(invalid="ignore"):
        inside = (y >= bottom) & (y < top) & (vy < 0.0)
    return inside.sum(axis=1), np.where(inside, -vy, 0.0).sum(axis=1)


@dataclass(frozen=True)
class Surface:
    """The bed's surface over the averaging window (heights above `base`, m) and the arrival speed on it (m/s)."""
    mean: float
    low: float             # the lowest frame's surface: what the critical height is judged against
    high: float
    frames: int            # frames with a surface
    arrival_speed: float
    arrival_err: float
    arrival_samples: int


def bed_surface(y: np.ndarray, vy: np.ndarray, volume: np.ndarray, *, diameter: float, cross_section: float,
                y_window: tuple[float, float], y_top: float, base: float = 0.0,
                zone_bottom: float | None = None) -> Surface:
    """The surface and arrival speed of frames y, vy (F, n) of the free beads: layers from the window's bottom to
    `y_top` (the box's top) or the drag zone's lower edge `zone_bottom`, the bulk fraction from those inside the
    window, heights measured above `base`."""
    if zone_bottom is not None:
        y_top = min(y_top, zone_bottom)
    thickness = LAYER * diameter
    edges = y_window[0] + thickness * np.arange(int(np.ceil((y_top - y_window[0]) / thickness)) + 1)
    centres = 0.5 * (edges[:-1] + edges[1:])
    fractions = layer_fractions(y, volume, edges, thickness * cross_section)
    window = (centres > y_window[0]) & (centres < y_window[1])
    # the bulk: the densest layer of the window, time-averaged (a window reaching the surface holds dilute layers
    # too, and a short bed's fraction still rises through it: the mean would put the surface too high)
    mean = fractions.mean(axis=0)
    bulk = float(mean[window].max()) if window.any() else float(mean[0])
    heights = surface_heights(fractions, centres, bulk)
    if zone_bottom is not None:
        heights = np.where(np.isnan(heights), zone_bottom, np.minimum(heights, zone_bottom))  # the bed meets the zone
    count, speed = arrival_sums(y, vy, heights, ARRIVAL_LAYER[0] * diameter, ARRIVAL_LAYER[1] * diameter,
                                ceiling=zone_bottom)
    blocks = block_index(len(count), blocks_for(len(count))) if len(count) >= 2 else np.zeros(len(count), int)
    with np.errstate(invalid="ignore", divide="ignore"):
        per_block = np.array([speed[blocks == b].sum() / count[blocks == b].sum() for b in np.unique(blocks)])
    total = int(count.sum())
    found = np.isfinite(heights)
    return Surface(mean=float(np.nanmean(heights)) - base if found.any() else np.nan,
                   low=float(np.nanmin(heights)) - base if found.any() else np.nan,
                   high=float(np.nanmax(heights)) - base if found.any() else np.nan, frames=int(found.sum()),
                   arrival_speed=float(speed.sum() / total) if total else np.nan,
                   arrival_err=float(standard_error_of_blocks(per_block)) if len(per_block) > 1 else np.nan,
                   arrival_samples=total)


def trajectory_surface(traj, *, y_window, t_start: float, base: float, depth: float | None = None,
                       zone_bottom: float | None = None) -> Surface:
    """`bed_surface` of a trajectory's free beads from `t_start` on, across its box in x (without one, the beads'
    extent, as the profiles take it) and z (or `depth`), below the drag zone's lower edge `zone_bottom` if given."""
    free = ~np.asarray(traj.fixed, bool)
    frames = np.flatnonzero(np.asarray(traj.time) >= t_start - 1e-9)
    radius = traj.radius[free]
    width = float(traj.box_hi[0] - traj.box_lo[0])
    if width <= 0:
        x = traj.position[:, free, 0]
        width = float(x.max() - x.min()) + 2.0 * float(radius.max())
    depth = float(traj.box_hi[2] - traj.box_lo[2]) if depth is None else depth
    if depth <= 0:
        raise ValueError("the trajectory has no box along z: give the domain depth for the bed's surface")
    return bed_surface(traj.position[frames][:, free, 1], traj.velocity[frames][:, free, 1],
                       4.0 / 3.0 * np.pi * radius ** 3, diameter=float(2.0 * radius.mean()),
                       cross_section=width * depth, y_window=tuple(y_window), y_top=float(traj.box_hi[1]), base=base,
                       zone_bottom=zone_bottom)
