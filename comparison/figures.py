"""Velocity-profile figures in the style of the paper's Figs. 3-4 and 12-14.

Panel (a): mean velocities <u>, <v>; panel (b): fluctuations u', v'; both against x/W from -1 to 1, in mm/s. One
marker style per run (open symbols, block-averaging error bars), one colour per component (u transverse, v
streamwise). Figs. 13-14 as the paper draws them hold two series, the paper's code (Numba, static model) and
LIGGGHTS (full linear model), replicas pooled; the report's appendix figure holds every engine and law.
A profile that covers only half the channel (all x/W >= 0) is mirrored about the centre line, as the paper does
with the experiment's half-channel data (Section 3.3).

Experimental points (Natarajan et al. 1995) come from an optional CSV, drawn as filled black-edged symbols:
    x_over_W   position across the channel, x/W (half channel: mirrored)
    quantity   one of u_mean, v_mean, u_std, v_std
    value      m/s
    error      optional, m/s. Where absent, fluctuations get the paper's error bars: 7 % of u' (transverse) and
               4 % of v' (streamwise) (Section 3.3); means get none.
No digitized tables are public (docs/verification.md): a user with digitized profiles supplies this file.
"""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

EXPERIMENT_ERROR = {"u_std": 0.07, "v_std": 0.04}   # relative, Natarajan et al. (1995) via Section 3.3
QUANTITIES = ("u_mean", "v_mean", "u_std", "v_std")
COLOURS = {"u": "tab:blue", "v": "tab:red"}
MARKERS = ("s", "o", "^", "D", "v", "P", "X", "<", ">")
LABELS = {"u_mean": r"$\langle u \rangle$", "v_mean": r"$\langle v \rangle$", "u_std": r"$u'$", "v_std": r"$v'$"}
MM = 1e3            # the figures draw velocities in mm/s (the profiles and the experiment's CSV are in m/s)


def read_experiment(path: str | Path) -> pd.DataFrame:
    """Digitized experimental points (columns above); the paper's relative errors filled in where none is given."""
    data = pd.read_csv(path)
    missing = {"x_over_W", "quantity", "value"} - set(data.columns)
    if missing:
        raise ValueError(f"{path}: experimental CSV lacks column(s) {sorted(missing)} "
                         f"(needs x_over_W, quantity, value[, error])")
    unknown = set(data["quantity"]) - set(QUANTITIES)
    if unknown:
        raise ValueError(f"{path}: unknown quantity {sorted(unknown)}; use one of {QUANTITIES}")
    relative = data["quantity"].map(EXPERIMENT_ERROR).fillna(0.0)
    default = (relative * data["value"]).abs()
    data["error"] = data["error"].fillna(default) if "error" in data else default
    return data


def _mirrored(x: np.ndarray, *columns: np.ndarray):
    """Half-channel data (all x/W >= 0) reflected to -x/W as well; full-width data unchanged."""
    if len(x) and np.nanmin(x) >= 0:
        return (np.concatenate([-x[::-1], x]),) + tuple(np.concatenate([c[::-1], c]) for c in columns)
    return (x,) + columns


def profile_figure(profiles: dict[str, pd.DataFrame], *, experiment: str | Path | None = None,
                   out: str | Path | None = None, title: str | None = None, dodge: float = 0.0) -> plt.Figure:
    """Two panels, (a) <u>, <v> and (b) u', v' against x/W, one marker per run; saved as PNG if `out` is given.

    profiles maps a run's legend label (e.g. "numba", "LIGGGHTS") to its channel-profile DataFrame. `dodge` shifts
    the runs apart along x/W by that much each (centred), so several runs in one bin do not hide each other.
    """
    fig, (ax_mean, ax_fluct) = plt.subplots(1, 2, figsize=(11, 5.5), constrained_layout=True)
    panels = {"mean": ax_mean, "std": ax_fluct}
    for k, (label, table) in enumerate(profiles.items()):
        marker = MARKERS[k % len(MARKERS)]
        for quantity in QUANTITIES:
            x, value, err = _mirrored(table["x_over_W"].to_numpy(float), MM * table[quantity].to_numpy(float),
                                      MM * table[f"{quantity}_err"].to_numpy(float))
            x = x + dodge * (k - 0.5 * (len(profiles) - 1))
            component, kind = quantity.split("_")
            panels[kind].errorbar(x, value, yerr=err, fmt=marker, mfc="none", ms=6, capsize=2,
                                  color=COLOURS[component], label="_nolegend_")
    # one legend for both panels: a marker per run, a colour per component (a label per run and quantity made
    # four columns of twelve that ran into each other below the panels)
    from matplotlib.lines import Line2D
    keys = [Line2D([], [], ls="none", marker=MARKERS[k % len(MARKERS)], mfc="none", ms=6, color="0.3", label=label)
            for k, label in enumerate(profiles)]
    keys += [Line2D([], [], ls="none", marker="s", ms=6, color=COLOURS[c], label=f"{LABELS[f'{c}_mean']}, "
                    f"{LABELS[f'{c}_std']}") for c in ("u", "v")]
    return _finish(fig, panels, ax_mean, ax_fluct, experiment, title, out, keys=keys)


def sweep_figure(profiles: dict[str, pd.DataFrame], *, experiment: str | Path | None = None,
                 out: str | Path | None = None, title: str | None = None) -> plt.Figure:
    """Fig. 12's layout for a parameter sweep: one shade per run, light to dark in the order given, lines joining
    each run's bins so the trend with the parameter reads at a glance; u in blues, v in reds, as profile_figure.

    profiles maps a legend label (e.g. "mu = 0.05") to its channel-profile DataFrame, in sweep order.
    """
    fig, (ax_mean, ax_fluct) = plt.subplots(1, 2, figsize=(11, 5.5), constrained_layout=True)
    panels = {"mean": ax_mean, "std": ax_fluct}
    maps = {"u": plt.get_cmap("Blues"), "v": plt.get_cmap("Reds")}
    count = len(profiles)
    for k, (label, table) in enumerate(profiles.items()):
        shade = 0.35 + 0.6 * (k / max(1, count - 1))
        marker = MARKERS[k % len(MARKERS)]
        for quantity in QUANTITIES:
            x, value, err = _mirrored(table["x_over_W"].to_numpy(float), MM * table[quantity].to_numpy(float),
                                      MM * table[f"{quantity}_err"].to_numpy(float))
            component, kind = quantity.split("_")
            colour = maps[component](shade)
            panels[kind].errorbar(x, value, yerr=err, fmt=f"-{marker}", mfc="none", ms=5, capsize=2, lw=1.0,
                                  color=colour, label=f"{LABELS[quantity]} {label}")
    return _finish(fig, panels, ax_mean, ax_fluct, experiment, title, out)


def _finish(fig, panels, ax_mean, ax_fluct, experiment, title, out, keys=None):
    """Experimental overlay, labels, legends and saving, shared by the profile and sweep figures; `keys`: one
    legend for the whole figure (with the experiment's entries) instead of one below each panel."""
    if experiment is not None:
        data = read_experiment(experiment)
        for quantity, rows in data.groupby("quantity"):
            x, value, err = _mirrored(rows["x_over_W"].to_numpy(float), MM * rows["value"].to_numpy(float),
                                      MM * rows["error"].to_numpy(float))
            component, kind = quantity.split("_")
            panels[kind].errorbar(x, value, yerr=err, fmt="o" if component == "u" else "s", ms=6, capsize=2,
                                  color=COLOURS[component], mec="black",
                                  label=f"{LABELS[quantity]} Natarajan et al. (1995)")
    ax_mean.set_ylabel(r"mean velocity $\langle u \rangle$, $\langle v \rangle$ (mm/s)")
    ax_fluct.set_ylabel(r"fluctuation velocity $u'$, $v'$ (mm/s)")
    for name, ax in zip("ab", (ax_mean, ax_fluct)):
        ax.set_xlabel("x / W")
        ax.set_xlim(-1.05, 1.05)
        ax.axhline(0.0, color="0.7", lw=0.8, zorder=0)
        ax.set_title(f"({name})", loc="left")
        ax.grid(alpha=0.3)
        # below the panel: inside it the legend would hide points near the walls, where the profiles differ most
        if keys is None:
            ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=2, frameon=False)
    if keys is not None:
        handles, labels = [], []
        for ax in (ax_mean, ax_fluct):  # the experiment's points, if any
            for h, text in zip(*ax.get_legend_handles_labels()):
                if text not in labels:
                    handles.append(h)
                    labels.append(text)
        fig.legend(handles=keys + handles, loc="outside lower center", ncol=4, fontsize=8, frameon=False)
    if title:
        fig.suptitle(title)
    if out is not None:
        Path(out).parent.mkdir(parents=True, exist_ok=True)
        from granval.integrity import written_whole
        with written_whole(out, keep_suffix=True) as partial:
            fig.savefig(partial, dpi=150, bbox_inches="tight")  # the legends below the panels, whole
    return fig


def clipped_label(centre: float, lo: float, hi: float) -> str:
    """What the verdict figure writes at its edge for a row beyond the axis: the difference and its interval, in
    margins."""
    return f"{centre:+.3g} [{lo:+.3g}, {hi:+.3g}]"


VERDICT_COLOURS = {"equivalent": "tab:green", "different": "tab:red", "inconclusive": "0.55"}
QUANTITY_LABELS = {"mass_flow_rate": "m-dot", "v_mean": "<v>", "u_mean": "<u>", "v_fluct": "v'", "u_fluct": "u'",
                   "beta": "beta"}


def verdict_figure(table: pd.DataFrame, *, out: str | Path | None = None, title: str | None = None,
                   limit: float = 4.0) -> plt.Figure:
    """Each verdict's difference and 90 % interval in units of its margin (the +-1 band shaded): what was compared,
    how far apart, how sure. One row per pair and quantity (replica pairs left out: the report counts them), one
    colour per verdict. Nothing is cut silently: a row reaching beyond +-`limit` margins ends in an arrow at the
    axis's edge, and its difference and interval (in margins) are written there."""
    rows = table[table["kind"] != "replica"].reset_index(drop=True)
    fig, ax = plt.subplots(figsize=(7.5, 0.8 + 0.19 * max(len(rows), 1)), constrained_layout=True)
    ax.axvspan(-1, 1, color="0.92", zorder=0, label="inside the margin")
    ax.axvline(0, color="0.6", lw=0.8)
    with np.errstate(invalid="ignore", divide="ignore"):
        centre = rows["difference"] / rows["margin"]
        lo, hi = rows["ci_low"] / rows["margin"], rows["ci_high"] / rows["margin"]
    for k, row in rows.iterrows():
        y = len(rows) - 1 - k
        colour = VERDICT_COLOURS.get(row["verdict"], "k")
        a, b = np.clip([lo[k], hi[k]], -limit, limit)
        ax.plot([a, b], [y, y], color=colour, lw=2.2, solid_capstyle="butt")
        if abs(centre[k]) <= limit:
            ax.plot(centre[k], y, "o", color=colour, ms=3.5)
        for end, raw in ((a, lo[k]), (b, hi[k])):
            if abs(raw) > limit:
                ax.annotate("", xy=(end + 0.35 * np.sign(raw), y), xytext=(end, y),
                            arrowprops=dict(arrowstyle="->", color=colour, lw=1.2))
        beyond = [v for v in (lo[k], centre[k], hi[k]) if np.isfinite(v) and abs(v) > limit]
        if beyond:   # written in a column right of the axis (left of it stand the row names)
            arrow = "\u2192" if beyond[0] > 0 else "\u2190"
            ax.text(limit + 0.6, y, f"{arrow} {clipped_label(centre[k], lo[k], hi[k])}", color=colour,
                    fontsize=6, va="center", ha="left", clip_on=False)
    ax.set_yticks(range(len(rows)))
    one_case = rows["case"].nunique() == 1
    ax.set_yticklabels([("" if one_case else f"{r.case}: ") + f"{r.pair}  {QUANTITY_LABELS.get(r.quantity, r.quantity)}"
                        for r in rows.iloc[::-1].itertuples()], fontsize=6.5)
    ax.set_xlim(-limit - 0.5, limit + 0.5)    # the written values of the rows beyond stand outside the axis
    ax.set_ylim(-0.7, len(rows) - 0.3)
    ax.set_xlabel("difference / margin (90 % interval)")
    for verdict, colour in VERDICT_COLOURS.items():
        ax.plot([], [], color=colour, lw=2.2, label=verdict)
    fig.legend(fontsize=7, loc="outside lower center", ncol=4, frameon=False)   # below the axis label, apart
    ax.grid(axis="x", alpha=0.3)
    if title:
        ax.set_title(title, fontsize=10)
    if out is not None:
        Path(out).parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(out, dpi=130, bbox_inches="tight")   # the values written beside the axis, whole
    return fig
