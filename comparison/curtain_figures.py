"""Figures of the particle curtain in the style of the paper's Figs. 6-8 (from `curtain.curtain_statistics`).

- Fig. 6: beta against x at several heights below the slit, one marker and shade per height (error bars: block
  standard errors);
- Figs. 7-8: maps of <u>, <v> (7) and u', v' (8) on the 2 D x 10 D grid, bins with fewer than 10 velocity
  samples left blank as the paper does;
- the curtain's width (edge to edge: the full width at 1/10 of the peak, and the FWHM) and its centreline beta
  against y, with the paper's values at the curtain's midpoint (y = -38.1 mm: 43 %, about 4 mm) and the
  experiment's (Wagner et al. 2012: 21 +- 2 %, 2 mm), drawn only where a whole row holds that height; a partial row
  at the box's bottom edge is left out.
Lengths are drawn in mm, y = 0 at the slit (Fig. 5's frame).
"""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.ticker  # noqa: E402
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
        with written_whole(out, keep_suffix=True) as partial:
            fig.savefig(partial, dpi=140, format="png")
    return fig


def _grid(stats: dict) -> pd.DataFrame:
    return pd.DataFrame(stats["grid"])


def _height_label(h: dict, slit_y: float) -> str:
    y = (h["y"] - slit_y) * MM
    return f"y = {h['paper_y'] * MM:.1f} mm (row at {y:.2f})" if h.get("paper_y") is not None else f"y = {y:.2f} mm"


def beta_figure(stats: dict, *, out=None, title: str | None = None) -> plt.Figure:
    """Fig. 6: beta(x) at the result's heights, lighter to darker downwards."""
    grid, slit_y, centre = _grid(stats), stats["setting"]["slit_y"], stats["grid_attrs"]["x_centre"]
    fig, ax, shades = _profile_axes("viridis")
    heights = stats["heights"]
    for k, h in enumerate(heights):
        _beta_line(ax, grid[grid["iy"] == h["iy"]], centre, k, len(heights), shades, _height_label(h, slit_y))
    ax.axhline(60, color="0.6", ls=":", lw=1)
    ax.text(ax.get_xlim()[0], 61, " paper: ~60 % just below the slit", fontsize=7, color="0.4")
    _beta_axes(ax, title or r"$\beta$ against x below the slit (Fig. 6)")
    return _save(fig, out)


def _profile_axes(colours: str):
    fig, ax = plt.subplots(figsize=(7.5, 5), constrained_layout=True)
    return fig, ax, plt.get_cmap(colours)


def _beta_line(ax, cut: pd.DataFrame, centre: float, k: int, n: int, shades, label: str):
    """One beta(x) profile of a grid row with its block errors, the k-th of n (marker and shade by k)."""
    cut = cut.sort_values("x")
    ax.errorbar((cut["x"] - centre) * MM, 100 * cut["beta"], yerr=100 * cut["beta_err"],
                fmt=f"-{MARKERS[k % len(MARKERS)]}", mfc="none", ms=5, capsize=2, lw=1.0,
                color=shades(0.85 * k / max(1, n - 1)), label=label)


def _beta_axes(ax, title: str):
    ax.set_xlabel("x (mm)")
    ax.set_ylabel(r"volume fraction $\beta$ (%)")
    ax.set_ylim(bottom=0)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper right")
    ax.set_title(title, fontsize=10)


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
    """(a) the curtain's edge-to-edge width and FWHM and (b) its centreline beta against y (whole rows), with the
    paper's and the experiment's values at the midpoint of the 76.2 mm curtain where a whole row holds it."""
    from granval.comparison.curtain import row_at
    rows, slit_y = pd.DataFrame(stats["rows"]), stats["setting"]["slit_y"]
    if "partial" in rows:
        rows = rows[~rows["partial"].astype(bool)]     # a row cut by the box's edge: fewer samples, edge artefacts
    y = (rows["y"] - slit_y) * MM
    fig, (ax_w, ax_b) = plt.subplots(1, 2, figsize=(9, 4.8), constrained_layout=True)
    if "edge_width" in rows:
        ax_w.plot(rows["edge_width"] * MM, y, "-o", mfc="none", color="tab:blue",
                  label="this run: edge to edge (width at 1/10 of the peak)")
    ax_w.plot(rows["width"] * MM, y, "--", color="tab:blue", lw=0.9, label="this run: FWHM of " r"$\beta(x)$")
    ax_b.plot(100 * rows["beta_centre"], y, "-s", mfc="none", color="tab:red", label="this run")
    low = min(float(y.min()), 0.0)
    if row_at(stats["rows"], slit_y + PAPER_MIDPOINT["y"] / MM) is not None:
        ax_w.plot(PAPER_MIDPOINT["width"], PAPER_MIDPOINT["y"], "k^", label="paper (k_n = 32 N/m)")
        ax_w.plot(EXPERIMENT_MIDPOINT["width"], EXPERIMENT_MIDPOINT["y"], "kD", mfc="none", label="Wagner et al. 2012")
        ax_b.plot(100 * PAPER_MIDPOINT["beta"], PAPER_MIDPOINT["y"], "k^", label="paper")
        ax_b.errorbar(100 * EXPERIMENT_MIDPOINT["beta"], EXPERIMENT_MIDPOINT["y"],
                      xerr=100 * EXPERIMENT_MIDPOINT["beta_err"], fmt="kD", mfc="none", label="Wagner et al. 2012")
    else:
        fig.supxlabel(f"the paper's and the experiment's values at the midpoint (y = -38.1 mm): not reached, below "
                      f"this domain's whole rows (the lowest: {low:.2f} mm)", fontsize=8, color="0.35")
    ax_w.set_xlabel("curtain width (mm)")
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


# --- Section 4.3: Fig. 9 (k_n and the curtain's width), Fig. 10 (soft-particle errors and cost), Fig. 11 ---------

PAPER_SOFTEST = dict(mass_flow_rate=100.0, beta=38.0, v_mean=27.0)   # % at the softest k_n (m-dot "nearly double")
ERROR_LABELS = dict(mass_flow_rate=r"$\dot m$", v_mean=r"$\langle v\rangle$", beta=r"$\beta$")


def kn_figure(runs: list[dict], *, out=None, title: str | None = None) -> plt.Figure:
    """Fig. 9: beta(x) of curtain runs at several k_n, at the row holding y = -38.1 mm (else the lowest row)."""
    from granval.comparison.soft import kn_row
    fig, ax, shades = _profile_axes("plasma")
    ordered = sorted(runs, key=lambda s: s["scale"]["normal_stiffness"])
    where = ""
    for k, stats in enumerate(ordered):
        row, reached = kn_row(stats)
        grid = _grid(stats)
        slit = stats["setting"]["slit_y"]
        where = "y = -38.1 mm" if reached else f"the lowest whole row, y = {(row['y'] - slit) * MM:.2f} mm"
        _beta_line(ax, grid[grid["iy"] == row["iy"]], stats["grid_attrs"]["x_centre"], k, len(ordered), shades,
                   f"k_n = {stats['scale']['normal_stiffness']:g} N/m: FWHM {row['width'] * MM:.2f} mm, "
                   f"sigma {row['sigma'] * MM:.3f} +- {row['sigma_err'] * MM:.3f} mm")
    depth = ordered[0]["scale"]["depth_diameters"] if ordered else float("nan")
    _beta_axes(ax, title or rf"$\beta$ against x at {where} for several $k_n$ (Fig. 9; depth {depth:.3g} D)")
    return _save(fig, out)


def soft_figure(table: pd.DataFrame, *, out=None, title: str | None = None) -> plt.Figure:
    """Fig. 10 with its cost axis: (a) the percent errors of m-dot, <v>, beta below the exit against k_n (N = 15
    runs against the resolved reference), the paper's values at its softest k_n marked; (b) each run's warm run
    time against k_n (compile apart), the reference's starred."""
    fig, (ax, ax_t) = plt.subplots(1, 2, figsize=(10.5, 4.6), constrained_layout=True)
    runs = table[~table["reference"]].sort_values("k_n")
    if "model_reference" in runs:        # the other friction models' references: no error against themselves
        runs = runs[~runs["model_reference"].astype(bool)]
    colours = dict(mass_flow_rate="tab:blue", v_mean="tab:green", beta="tab:red")
    # one line per engine and friction model (the paper's model solid), 90 % intervals where the table has them
    # an RK2 point (the tag word rk2, granval/matrix.py) is a series of its own, not a point of Verlet's line
    rk2 = runs["tag"].str.split("-").apply(lambda words: "rk2" in words)
    models = (list(runs.groupby(["engine", "tangential", runs["tag"].str.contains("law"), rk2], sort=False))
              if "tangential" in runs else [(("numba", "static", False, False), runs)])
    for k, (q, label) in enumerate(ERROR_LABELS.items()):
        for (engine, tangential, law, is_rk2), group in models:
            paper = engine == "numba" and tangential == "static" and not law and not is_rk2
            lo, hi = (group[f"{q}_error"] - group[f"{q}_error_lo"], group[f"{q}_error_hi"] - group[f"{q}_error"]) \
                if f"{q}_error_lo" in group else (group[f"{q}_error_se"], group[f"{q}_error_se"])
            name = "" if len(models) == 1 else (f", {engine} {tangential}{' (LIGGGHTS law)' if law else ''}"
                                                f"{' RK2' if is_rk2 else ''}")
            ax.errorbar(group["k_n"], group[f"{q}_error"], yerr=[lo, hi], fmt=f"{'-' if paper else ':'}{MARKERS[k]}",
                        mfc="none" if paper else colours[q], capsize=3, color=colours[q],
                        label=f"{label} (this study{name})")
        if len(runs):
            ax.plot(runs["k_n"].min(), PAPER_SOFTEST[q], marker=MARKERS[k], ls="none", color=colours[q], ms=9,
                    alpha=0.45, label=f"{label}: the paper at its softest k_n")
    ax.axhline(0, color="0.5", lw=0.8)
    ax.set_xscale("log")
    ax.set_xlabel(r"$k_n$ (N/m), N = 15")
    ax.set_ylabel("error against the resolved reference (%)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7, loc="best")
    ax.set_title("(a) errors just below the hopper exit", loc="left", fontsize=10)
    ax_t.plot(runs["k_n"], runs["run_seconds"], "-o", mfc="none", color="k", label="N = 15")
    ref = table[table["reference"]]
    ax_t.plot(ref["k_n"], ref["run_seconds"], "*", ms=12, color="tab:orange",
              label=f"reference (N = {ref['N'].iloc[0]:g})" if len(ref) else "reference")
    ax_t.set_xscale("log")
    ax_t.set_yscale("log")
    ax_t.set_xlabel(r"$k_n$ (N/m)")
    ax_t.set_ylabel("warm run time (s, one thread; compile apart)")
    ax_t.grid(alpha=0.3, which="both")
    ax_t.legend(fontsize=7)
    ax_t.set_title("(b) what each run costs", loc="left", fontsize=10)
    for axis in (ax.xaxis, ax_t.xaxis, ax_t.yaxis):
        axis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    if title:
        fig.suptitle(title, fontsize=10)
    return _save(fig, out)


def scaled_figure(stats: dict, scaled: dict, *, out=None, title: str | None = None) -> plt.Figure:
    """Fig. 11: beta(x) at the curtain's heights scaled by the measured exit errors under free fall (solid), the
    unscaled profiles (Fig. 6) faint, and the experiment's 21 +- 2 % band."""
    grid, slit_y, centre = _grid(stats), stats["setting"]["slit_y"], stats["grid_attrs"]["x_centre"]
    fig, ax, shades = _profile_axes("viridis")
    heights = scaled["heights"]
    for k, h in enumerate(heights):
        row = grid[grid["iy"] == h["iy"]].sort_values("x")
        colour = shades(0.85 * k / max(1, len(heights) - 1))
        x = (row["x"] - centre) * MM
        ax.plot(x, 100 * row["beta"], ":", color=colour, lw=0.8)
        ax.plot(x, 100 * h["factor"] * row["beta"], f"-{MARKERS[k % len(MARKERS)]}", mfc="none", ms=5, lw=1.2,
                color=colour, label=f"{_height_label(h, slit_y)}: x {h['factor']:.2f}")
    ax.axhspan(100 * (EXPERIMENT_MIDPOINT["beta"] - EXPERIMENT_MIDPOINT["beta_err"]),
               100 * (EXPERIMENT_MIDPOINT["beta"] + EXPERIMENT_MIDPOINT["beta_err"]), color="0.85", zorder=0,
               label="Wagner et al. 2012 at the midpoint: 21 +- 2 %")
    _beta_axes(ax, title or (rf"$\beta$ scaled for $e_\beta$ = {100 * scaled['e_beta']:+.0f} %, "
                             rf"$e_v$ = {100 * scaled['e_v']:+.0f} % under free fall (Fig. 11; dotted: unscaled)"))
    return _save(fig, out)
