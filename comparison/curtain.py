"""Section 4 statistics of a particle-curtain run, taken from the scene stored in the run (engine-blind).

From one trajectory of `scenes/curtain.toml` (either engine), with every setting read from the scene text the run
carries (its preset, side walls, slit, periodic depth, [statistics] start):
- the 2 D x 10 D grid of Section 4.1 (`profiles.curtain_profile`): <u>, <v>, u', v' (bins with at least 10
  velocity samples) and beta, over the hopper's width and from the slit (y = 0, the top row) down to the bottom of
  the domain;
- beta against x at the paper's heights of Fig. 6 (PAPER_HEIGHTS, y = 0 to -76.2 mm below the slit). A height is
  the grid row that contains it; heights below the run's domain are left out and, where fewer than
  MIN_PAPER_HEIGHTS of them lie inside it (the small presets), up to MAX_HEIGHTS rows spread evenly from the slit
  to the bottom join them and the result says so (`heights_from`);
- per row: the centreline beta (beta(x) interpolated at the centre line), the curtain width and a shape factor, its
  velocity samples and whether it is `partial`: a row cut short by the box's bottom (the grid runs down from the
  slit in 10 D steps) holds fewer samples than a whole one and its width and shape are edge artefacts; the heights,
  the figures and the report leave such a row out or mark it;
- the mass flow rate through the slit plane (`flow.mass_flow_rate`), also per unit depth, with what sets it: the
  passages per bead in the window and the share of the beads in the bed (`inventory`). Where the bed vanishes the
  periodic loop starves the slit and m-dot is the beads' mass over the time of one loop (free fall and the drag
  zone), not the hopper's discharge: it then cannot depend on k_n;
- the bed's height above the slit over the averaging window (`bed_height`: its half-fraction surface), to set
  beside the critical height `granval drain` measures on the same hopper and the same surface
  (scenes/curtain_drain.toml; Section 4.1: H >= 71.2 mm = 4 (2W)).

Width: the full width at half maximum (FWHM) of beta(x), each half-maximum crossing interpolated linearly between
bin centres, walking outwards from the highest bin. Edge width: the same at EDGE_FRACTION (1/10) of the peak, the
curtain's extent from edge to edge: the measure the report compares with the paper's "approximately 4 mm wide" (read
off its Fig. 6) and the experiment's 2 mm (the curtain's visible thickness in Wagner et al. 2012), neither of which
is a half-maximum width. Shape: FWHM / (2 sqrt(2 ln 2) sigma), sigma the second moment of
beta(x) about its centroid: 1 for a Gaussian, 1.47 for a uniform (top-hat) profile; it says whether a profile is
"Gaussian-like" (the paper, at -19.3 mm) or "nearly uniform" (just below the slit).

Velocities are the displacement velocities of Section 3.3 at the paper's 30 frames/s where the averaging window holds
at least MIN_PAIRS such frame pairs; a shorter run (the ci preset lasts 0.04 s) uses every stored frame instead,
and the frame rate used is part of the result.
"""
from __future__ import annotations

import numpy as np
import pandas as pd

from granval.comparison.blocks import blocks_for
from granval.comparison.flow import mass_flow_rate
from granval.comparison.from_scene import settings_of, walls_span
from granval.comparison.profiles import curtain_profile
from granval.comparison.velocities import PAPER_FRAME_RATE, output_interval
from granval.overrides import scene_of_run
from granval.trajectory import Trajectory

PAPER_HEIGHTS = (0.0, -0.0193, -0.0381, -0.0572, -0.0762)   # m below the slit: Fig. 6 (0 to H_c = -76.2 mm)
MIN_PAPER_HEIGHTS = 3    # fewer of the paper's heights inside the domain: every grid row is a height
MAX_HEIGHTS = 6          # ... at most this many rows, spread evenly from the slit down
MIN_PAIRS = 10           # fewer 30 fps frame pairs in the window: the velocities use every stored frame
GAUSSIAN_FWHM = 2.0 * np.sqrt(2.0 * np.log(2.0))   # FWHM / sigma of a Gaussian
EDGE_FRACTION = 0.1      # the edge width: full width at this fraction of the peak (2.15 sigma each side: 4.29 sigma)
BED_SPEED = 0.1          # m/s: without a drag zone, a bead above the slit slower than half this is in the bed
BED_LAYER = 1.0          # D: the layers of the bed's volume-fraction profile above the slit (surface.py's LAYER)
WHOLE_ROW = 1.0 - 1e-6   # a row lower than this fraction of the tallest is cut by the box: partial


def frame_rate_for(traj: Trajectory, t_start: float) -> float:
    """The paper's 30 frames/s if the window holds MIN_PAIRS pairs of such frames, else every stored frame."""
    span = float(traj.time[-1]) - t_start
    if span * PAPER_FRAME_RATE >= MIN_PAIRS:
        return PAPER_FRAME_RATE
    return 1.0 / output_interval(traj.time)


def full_width_half_maximum(x: np.ndarray, beta: np.ndarray) -> float:
    """FWHM of a profile beta(x) (bin centres): half-maximum crossings interpolated linearly, walking outwards from
    the highest bin; a side that never drops to half the maximum ends at its outermost centre. NaN if beta <= 0."""
    return full_width_at(x, beta, 0.5)


def full_width_at(x: np.ndarray, beta: np.ndarray, fraction: float) -> float:
    """The full width of beta(x) at `fraction` of its peak, crossings interpolated linearly between bin centres as
    in `full_width_half_maximum` (fraction 0.5); `EDGE_FRACTION`: the edge width."""
    x, beta = np.asarray(x, float), np.asarray(beta, float)
    if not len(beta) or not np.nanmax(beta) > 0:
        return np.nan
    top = int(np.nanargmax(beta))
    half = fraction * beta[top]

    def crossing(step):
        k = top
        while 0 <= k + step < len(beta):
            if beta[k + step] < half:
                a, b = beta[k], beta[k + step]
                return x[k] + (x[k + step] - x[k]) * (a - half) / (a - b)
            k += step
        return x[k]
    return float(crossing(+1) - crossing(-1))


def shape_factor(x: np.ndarray, beta: np.ndarray) -> float:
    """FWHM / (2 sqrt(2 ln 2) sigma), sigma from the second moment of beta(x): 1 Gaussian, 1.47 uniform."""
    x, beta = np.asarray(x, float), np.nan_to_num(np.asarray(beta, float))
    total = beta.sum()
    if not total > 0:
        return np.nan
    centre = (beta * x).sum() / total
    sigma = np.sqrt((beta * (x - centre) ** 2).sum() / total)
    return float(full_width_half_maximum(x, beta) / (GAUSSIAN_FWHM * sigma)) if sigma > 0 else np.nan


def spread(x: np.ndarray, beta: np.ndarray, beta_err: np.ndarray) -> tuple[float, float]:
    """(sigma, its standard error): the second moment of beta(x) about its centroid, the error propagated to first
    order from independent bin errors, d(sigma^2)/d(beta_i) = ((x_i - c)^2 - sigma^2) / sum(beta)."""
    x, beta, err = (np.nan_to_num(np.asarray(a, float)) for a in (x, beta, beta_err))
    total = beta.sum()
    if not total > 0:
        return np.nan, np.nan
    centre = (beta * x).sum() / total
    var = (beta * (x - centre) ** 2).sum() / total
    if not var > 0:
        return np.nan, np.nan
    var_err = np.sqrt(((((x - centre) ** 2 - var) * err) ** 2).sum()) / total
    return float(np.sqrt(var)), float(var_err / (2.0 * np.sqrt(var)))


def rows_of(grid: pd.DataFrame) -> pd.DataFrame:
    """One line per grid row, top (the slit) first: y, centreline beta, peak beta, FWHM, edge width, shape factor,
    sigma (the second moment, with its error), the velocity samples, `partial` (a row cut short by the box: fewer
    samples, edge artefacts) and the sample-weighted mean u', v' over the row's bins (Fig. 8)."""
    centre = grid.attrs["x_centre"]
    tallest = float((grid["y_hi"] - grid["y_lo"]).max())
    out = []
    for iy, row in sorted(grid.groupby("iy"), key=lambda item: -item[1]["y"].iloc[0]):
        row = row.sort_values("x")
        x, beta = row["x"].to_numpy(float), row["beta"].to_numpy(float)
        filled = np.isfinite(row["u_std"]) & np.isfinite(row["v_std"])
        n = row["n"].to_numpy(float)[filled]
        weights = n / n.sum() if n.sum() > 0 else n
        sigma, sigma_err = spread(x, beta, row["beta_err"].to_numpy(float))
        out.append(dict(iy=int(iy), y=float(row["y"].iloc[0]), y_lo=float(row["y_lo"].iloc[0]),
                        y_hi=float(row["y_hi"].iloc[0]), beta_centre=float(np.interp(centre, x, beta)),
                        beta_max=float(beta.max()), width=full_width_half_maximum(x, beta),
                        edge_width=full_width_at(x, beta, EDGE_FRACTION),
                        shape=shape_factor(x, beta), sigma=sigma, sigma_err=sigma_err, samples=int(row["n"].sum()),
                        partial=bool(float(row["y_hi"].iloc[0] - row["y_lo"].iloc[0]) < WHOLE_ROW * tallest),
                        u_std=float((weights * row["u_std"][filled]).sum()) if filled.any() else np.nan,
                        v_std=float((weights * row["v_std"][filled]).sum()) if filled.any() else np.nan,
                        v_mean=float((weights * row["v_mean"][filled]).sum()) if filled.any() else np.nan))
    return pd.DataFrame(out)


def heights_of(rows: pd.DataFrame, slit_y: float) -> tuple[list[dict], str]:
    """The heights beta(x) is shown at, top first, and where they come from: the paper's Fig. 6 heights that lie
    inside the grid ('paper'); or, where fewer than MIN_PAPER_HEIGHTS of them do, those joined by up to
    MAX_HEIGHTS rows spread evenly from the top row to the lowest whole one ('rows'). A partial row is none of
    them: a height that only a partial row holds is not reached."""
    inside = {}
    for h in PAPER_HEIGHTS:
        row = row_at(rows, slit_y + h)
        if row is not None:
            inside.setdefault(int(row["iy"]), h)
    source = "paper" if len(inside) >= MIN_PAPER_HEIGHTS else "rows"
    picked = set(inside)
    if source == "rows":
        whole = rows[~_partial(rows)]
        spread = np.unique(np.linspace(0, len(whole) - 1, MAX_HEIGHTS).round().astype(int))
        picked |= {int(whole["iy"].iloc[k]) for k in spread}
    out = [dict(paper_y=inside.get(int(r.iy)), iy=int(r.iy), y=float(r.y)) for r in rows.itertuples()
           if int(r.iy) in picked]
    return out, source


def _partial(rows) -> np.ndarray:
    """The rows' `partial` flags (False for statistics written before rows carried them)."""
    rows = pd.DataFrame(rows)
    return rows["partial"].astype(bool).to_numpy() if "partial" in rows else np.zeros(len(rows), bool)


def row_at(rows, y: float) -> dict | None:
    """The whole grid row holding height y (absolute, m), or None where no whole row does: y lies below the domain,
    or only in the partial row at its bottom edge (fewer samples: not a measurement at y)."""
    rows = pd.DataFrame(rows)
    hit = rows[(rows["y_lo"] <= y + 1e-12) & (y <= rows["y_hi"] + 1e-12) & ~_partial(rows)]
    return hit.iloc[0].to_dict() if len(hit) else None


def inventory(traj: Trajectory, slit_y: float, t_start: float, crossings: int, slow: float) -> dict:
    """What sets the window's m-dot: the net passages per free bead, and the share of the free beads in the bed (above
    the slit and slower than `slow`: half the drag zone's terminal velocity, which every bead falling from the zone
    exceeds) over the window's frames, its mean and least. A bed that vanishes (least share near 0) means the loop
    starves the slit: every bead is in free fall and passes about once per loop, and m-dot is the beads' mass times
    the passages over the window, set by the loop's time (gravity, the box, the drag zone), not by k_n."""
    free = ~traj.fixed
    frames = traj.time >= t_start - 1e-9 * max(1.0, float(traj.time[-1]))
    y, v = traj.position[frames][:, free, 1], traj.velocity[frames][:, free]
    bed = (y >= slit_y) & (np.linalg.norm(v, axis=-1) < slow)
    count = int(free.sum())
    share = bed.mean(axis=1) if bed.size else np.array([np.nan])
    return dict(free_particles=count, passages_per_bead=crossings / count if count else np.nan,
                bed_share=float(share.mean()), bed_share_min=float(share.min()), bed_speed=float(slow))


def open_width(height, *, half_width: float, slit: float, angle: float) -> np.ndarray:
    """The hopper's width (m) at `height` above the slit: between the plates, slit + 2 h / tan(alpha) (alpha from
    the horizontal, [hopper] angle), and the side walls' 2W above the plates' top, h = (W - slit / 2) tan(alpha)."""
    h = np.maximum(np.asarray(height, float), 0.0)
    return np.minimum(2.0 * half_width, slit + 2.0 * h / np.tan(np.radians(angle)))


def bed_height(y, volume, *, slit_y: float, y_top: float, diameter: float, half_width: float, slit: float,
               angle: float, depth: float) -> dict:
    """The bed's surface above the slit in frames y (F, n) of the free beads' centres (sphere volumes (n,)): per
    frame the height where the volume fraction in layers BED_LAYER D thick from the slit up to `y_top` (the beads'
    volume over the layer's open volume, `open_width` times `depth`), going up from the slit, first falls below half
    the bed's bulk value (the densest layer of the profile averaged over the frames that hold a bed), interpolated
    between layer centres (comparison/surface.py's `layer_fractions`, `surface_heights`). A frame whose lowest
    layer, just above the slit, is below half the bulk has no bed: height 0 (`empty_frames` counts them; a flowing
    bed's throat is as dense as its bulk to within Beverloo's empty annulus). `y_top` is the drag zone's lower edge
    (the box's top without one): the zone's slowed beads can be nearly as dense as the bed, so the layers stop there,
    and a frame dense up to it has the bed meet the zone, its height the edge's (`at_top` counts them, as
    surface.py's `bed_surface` reads a channel's bed). Heights in m above the slit: the mean, the lowest and the
    highest frame's, with the frames and the bulk fraction."""
    from granval.comparison.surface import HALF, held_bulk, layer_fractions, surface_heights
    thickness = BED_LAYER * diameter
    edges = slit_y + thickness * np.arange(int(np.ceil((y_top - slit_y) / thickness)) + 1)
    centres = 0.5 * (edges[:-1] + edges[1:])
    layer_volume = open_width(centres - slit_y, half_width=half_width, slit=slit, angle=angle) * depth * thickness
    fractions = layer_fractions(np.asarray(y, float), np.asarray(volume, float), edges, layer_volume)
    if not len(fractions):
        return dict(height=np.nan, height_low=np.nan, height_high=np.nan, frames=0, empty_frames=0, at_top=0,
                    bulk_fraction=np.nan, layer=thickness, half=HALF)
    bulk = held_bulk(fractions)   # the frames that hold a bed: a bed drained in some frames dilutes no other's
    empty = fractions[:, 0] < HALF * bulk if bulk > 0 else np.ones(len(fractions), bool)
    surface = surface_heights(fractions, centres, bulk)
    at_top = ~empty & ~np.isfinite(surface)          # dense up to the layers' top: the bed meets the drag zone
    heights = np.where(empty, slit_y, np.where(at_top, y_top, surface)) - slit_y
    return dict(height=float(heights.mean()), height_low=float(heights.min()), height_high=float(heights.max()),
                frames=len(heights), empty_frames=int(empty.sum()), at_top=int(at_top.sum()), bulk_fraction=bulk,
                layer=thickness, half=HALF)


def curtain_statistics(traj: Trajectory, *, t_start: float | None = None) -> dict:
    """Section 4's quantities of one curtain run as a JSON-ready dict (grid, rows, heights, flow, scale)."""
    scene = scene_of_run(traj.attrs)
    if scene is None or scene.hopper is None:
        raise ValueError("the run carries no scene with a [hopper]: not a curtain run")
    s = settings_of(traj, scene, t_start=t_start)
    slit_y = s.slit_y if s.slit_y is not None else scene.hopper.y
    sides = walls_span(scene, 0) or (float(traj.box_lo[0]), float(traj.box_hi[0]))
    bottom = float(traj.box_lo[1])
    if not bottom < slit_y:
        raise ValueError(f"the domain has no room below the slit (box bottom {bottom:g} m, slit {slit_y:g} m)")
    rate = frame_rate_for(traj, s.t_start)
    pairs = int(np.floor((traj.time[-1] - s.t_start) * rate + 1e-6))
    blocks = blocks_for(pairs)
    grid = curtain_profile(traj, x_range=sides, y_range=(bottom, slit_y), depth=s.depth, t_start=s.t_start,
                           n_blocks=blocks, frame_rate=rate)
    rows = rows_of(grid)
    heights, source = heights_of(rows, slit_y)
    flow = mass_flow_rate(traj, slit_y, t_start=s.t_start, n_blocks=blocks)
    depth = grid.attrs["depth"]
    free = ~np.asarray(traj.fixed, bool)
    frames = np.flatnonzero(np.asarray(traj.time) >= s.t_start - 1e-9 * max(1.0, float(traj.time[-1])))
    ceiling = float(traj.box_hi[1]) if scene.drag is None else min(float(traj.box_hi[1]), scene.drag.lo[1])
    bed = bed_height(traj.position[frames, :, 1][:, free], 4.0 / 3.0 * np.pi * traj.radius[free] ** 3, slit_y=slit_y,
                     y_top=ceiling, diameter=grid.attrs["D"], half_width=scene.hopper.half_width,
                     slit=scene.hopper.slit, angle=scene.hopper.angle, depth=depth)
    return dict(
        grid=grid.to_dict(orient="list"), grid_attrs={k: float(v) for k, v in grid.attrs.items()},
        rows=rows.to_dict(orient="list"), heights=heights, heights_from=source, bed=bed,
        flow=dict(rate=flow.rate, err=flow.err, per_depth=flow.rate / depth, per_depth_err=flow.err / depth,
                  crossings=flow.crossings, duration=flow.duration,
                  **inventory(traj, slit_y, s.t_start, flow.crossings,
                              0.5 * (scene.drag.terminal_velocity if scene.drag is not None else BED_SPEED))),
        setting=dict(slit_y=slit_y, t_start=s.t_start, frame_rate=rate, pairs=pairs, n_blocks=blocks, depth=depth,
                     x_range=list(sides), y_range=[bottom, slit_y]),
        scale=dict(free_particles=int((~traj.fixed).sum()), normal_stiffness=scene.contact.normal_stiffness,
                   steps_per_collision=scene.time.steps_per_collision, half_width=scene.hopper.half_width,
                   slit=scene.hopper.slit, angle=scene.hopper.angle, depth=depth,
                   depth_diameters=depth / grid.attrs["D"], curtain_length=slit_y - bottom,
                   diameter=grid.attrs["D"], duration=scene.time.duration))


def run_curtain_statistics(run) -> dict:
    """curtain_statistics of the trajectory file `run`, with the run's facts (engine, steps, wall time, ...)."""
    from granval.comparison.runstats import RUN_KEYS, _plain
    from granval.trajectory import read_trajectory
    traj = read_trajectory(run)
    out = curtain_statistics(traj)
    attrs = traj.attrs
    info = {key: _plain(attrs[key]) for key in RUN_KEYS + ("setup_s", "process_s") if key in attrs}
    info.update(preset=str(_plain(attrs.get("preset", "")) or ""), scene_path=str(_plain(attrs.get("scene_path", ""))),
                frames=int(len(traj.time)))
    return dict(run=str(run), info=info, **out)
