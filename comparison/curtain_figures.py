"""Figures of the particle curtain in the style of the paper's Figs. 6-8 (from `curtain.curtain_statistics`).

- Fig. 6: beta against x at several heights below the slit, one marker and shade per height (error bars: block
  standard errors);
- Figs. 7-8: maps of <u>, <v> (7) and u', v' (8) on the 2 D x 10 D grid, bins with fewer than 10 velocity
  samples left blank as the paper does;
- the curtain's width (FWHM of beta(x)) and its centreline beta against y, with the paper's values at the curtain's
  midpoint (y = -38.1 mm: 43 %, about 4 mm) and the experiment's (Wagner et al. 2012: 21 +- 2 %, 2 mm).
Lengths are drawn in mm, y = 0 at the slit (Fig. 5's frame).
"""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from granval.comparison.figures import LABELS, MARKERS  # noqa: E402
from granval.integrity import written_whole  # noqa: E402

MM = 1e3
PAPER_MIDPOINT = dict(y=-38.1, beta=0.43, width=4.0)             # Section 4.3, Fig. 6
EXPERIMENT_MIDPOINT = dict(y=-38.1, beta=0.21, beta_err=0.02, width=2.0)   # Wagner et al. (2012) via Section 4.3


def _save(fig, out):
    if out is not None:
        Path(out).parent.mkdir(parents=True, exist_ok=True)
        with written_whole(out) as partial:
            fig.savefig(partial, dpi=140, format="png")
    return fig


def _grid(stats: dict) -> pd.DataFrame:
    return pd.DataFrame(stats["grid"])


def _height_label(h: dict, slit_y: float) -> str:
    y = (h["y"] - slit_y) * MM
    return f"y = {h['paper_y'] * MM:.1f} mm (row at {y:.2f})" if h.get("paper_y") is not None else f"y = {y:.2f} mm"


def beta_figure(stats: dict, *, out=None, title: str | None = None) -> plt.Figure:
    """Fig. 6: beta(x) at the result's heights, lighter to darker downwards."""
    grid, slit_y = _grid(stats), stats["setting"]["slit_y"]
    centre = stats["grid_attrs"]["x_centre"]
    fig, ax = plt.subplots(figsize=(7.5, 5), constrained_layout=True)
    shades = plt.get_cmap("viridis")
    heights = stats["heights"]
    for k, h in enumerate(heights):
        row = grid[grid["iy"] == h["iy"]].sort_values("x")
        ax.errorbar((row["x"] - centre) * MM, 100 * row["beta"], yerr=100 * row["beta_err"],
                    fmt=f"-{MARKERS[k % len(MARKERS)]}", mfc="none", ms=5, capsize=2, lw=1.0,
                    color=shades(0.85 * k / max(1, len(heights) - 1)), label=_height_label(h, slit_y))
    ax.axhline(60, color="0.6", ls=":", lw=1)
    ax.text(ax.get_xlim()[0], 61, " paper: ~60 % just below the slit", fontsize=7, color="0.4")
    ax.set_xlabel("x (mm)")
    ax.set_ylabel(r"volume fraction $\beta$ (%)")
    ax.set_ylim(bottom=0)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper right")
    ax.set_title(title or r"$\beta$ against x below the slit (Fig. 6)", fontsize=10)
    return _save(fig, out)


def field_figure(stats: dict, quantities: tuple[str, ...], *, out=None, title: str | None = None) -> plt.Figure:
    """Figs. 7-8: maps of the given quantities (u_mean, v_mean or u_std, v_std) on the bin grid, m/s."""
    grid, slit_y = _grid(stats), stats["setting"]["slit_y"]
    centre = stats["grid_attrs"]["x_centre"]
    x_edges = np.unique(np.concatenate([grid["x_lo"], grid["x_hi"]]))
    y_edges = np.unique(np.concatenate([grid["y_lo"], grid["y_hi"]]))
    nx, ny = len(x_edges) - 1, len(y_edges) - 1
    fig, axes = plt.subplots(1, len(quantities), figsize=(4.2 * len(quantities), 5.2), constrained_layout=True,
                             squeeze=False)
    for name, ax, quantity in zip("abcd", axes[0], quantities):
        values = np.full((ny, nx), np.nan)
        # rows of the profile are numbered from the bottom edge upwards (profiles.py: ascending edges)
        values[grid["iy"].to_numpy(int), grid["ix"].to_numpy(int)] = grid[quantity].to_numpy(float)
        diverging = quantity.endswith("mean")
        limit = np.nanmax(np.abs(values)) if np.isfinite(values).any() else 1.0
        mesh = ax.pcolormesh((x_edges - centre) * MM, (y_edges - slit_y) * MM, np.ma.masked_invalid(values),
                             cmap="RdBu_r" if diverging else "magma",
                             vmin=-limit if diverging else 0.0, vmax=limit, shading="flat")
        fig.colorbar(mesh, ax=ax, shrink=0.85, label=f"{LABELS[quantity]} (m/s)")
        ax.set_xlabel("x (mm)")
        ax.set_ylabel("y (mm)")
        ax.set_aspect("equal")
        ax.set_title(f"({name}) {LABELS[quantity]}", loc="left", fontsize=10)
    if title:
        fig.suptitle(title, fontsize=10)
    return _save(fig, out)


def width_figure(stats: dict, *, out=None, title: str | None = None) -> plt.Figure:
    """(a) the curtain's FWHM and (b) its centreline beta against y, with the paper's and the experiment's values
    at the midpoint of the 76.2 mm curtain (drawn where the axis reaches them)."""
    rows, slit_y = pd.DataFrame(stats["rows"]), stats["setting"]["slit_y"]
    y = (rows["y"] - slit_y) * MM
    fig, (ax_w, ax_b) = plt.subplots(1, 2, figsize=(9, 4.8), constrained_layout=True)
    ax_w.plot(rows["width"] * MM, y, "-o", mfc="none", color="tab:blue", label="this run: FWHM of " r"$\beta(x)$")
    ax_b.plot(100 * rows["beta_centre"], y, "-s", mfc="none", color="tab:red", label="this run")
    low = min(float(y.min()), 0.0)
    if low <= PAPER_MIDPOINT["y"]:
        ax_w.plot(PAPER_MIDPOINT["width"], PAPER_MIDPOINT["y"], "k^", label="paper (k_n = 32 N/m)")
        ax_w.plot(EXPERIMENT_MIDPOINT["width"], EXPERIMENT_MIDPOINT["y"], "kD", mfc="none", label="Wagner et al. 2012")
        ax_b.plot(100 * PAPER_MIDPOINT["beta"], PAPER_MIDPOINT["y"], "k^", label="paper")
        ax_b.errorbar(100 * EXPERIMENT_MIDPOINT["beta"], EXPERIMENT_MIDPOINT["y"],
                      xerr=100 * EXPERIMENT_MIDPOINT["beta_err"], fmt="kD", mfc="none", label="Wagner et al. 2012")
    else:
        fig.supxlabel(f"the paper's and the experiment's values at the midpoint (y = -38.1 mm) lie below this "
                      f"domain (its lowest row: {low:.2f} mm)", fontsize=8, color="0.35")
    ax_w.set_xlabel("curtain width, FWHM (mm)")
    ax_b.set_xlabel(r"centreline $\beta$ (%)")
    for name, ax in zip("ab", (ax_w, ax_b)):
        ax.set_ylabel("y (mm)")
        ax.set_xlim(0, 1.15 * ax.get_xlim()[1])
        ax.set_ylim(top=0)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="best")
        ax.set_title(f"({name})", loc="left")
    if title:
        fig.suptitle(title, fontsize=10)
    return _save(fig, out)
