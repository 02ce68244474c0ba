"""The draining hopper (Section 3.2): mass flow rate against the falling bed height, the critical height above which
it stops depending on the height, and the slot-discharge rate it should match.

Without recycling the bed height H falls steadily while particles leave through the slit; `mass_flow_history`
gives the rate and H in consecutive time windows. H is the bed's surface, where the volume fraction of 1 D layers
across the channel above the hopper plates falls below half its bulk (comparison/surface.py): the height the
Appendix A regime check and the curtain report measure their flowing beds by, so the critical height is set beside
the same height (`critical_height`). The 0.99 quantile of the bead tops, a few D higher, is kept beside it
(`bed_top`, `critical_top`). Above a critical height the walls carry the bed's weight
(Janssen) and the rate is constant (the paper: H about 0.2 m); below it, once the bed is down to the hopper, the
rate falls. The plateau is compared with Beverloo's slot form (Beverloo, Leniger & van de Velde 1961; Nedderman,
"Statics and kinematics of granular materials", 1992, Ch. 10, for a rectangular orifice of width b and length L):

    W = C rho_b sqrt(g) (L - k D) (b - k D)^1.5,   C about 1.03, k = 1.4-1.5 (1.5 for glass beads),

rho_b = phi rho the bulk density of the flowing bed. Both lengths lose the empty annulus k D / 2 at each edge of the
orifice. A slot that is periodic along its length (the curtain's periodic depth) has no ends, so no annulus along
L: its rate is the long slot's rate per length times L, W = C rho_b sqrt(g) L (b - k D)^1.5 (`periodic=True`). At a
depth of 3 D with k = 1.5 the walled form's L - k D = 1.5 D would halve the rate of a slot that has no end walls.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

from granval.comparison.flow import mass_flow_history
from granval.generators import hopper_top
from granval.trajectory import Trajectory

# Beverloo's constants as found for rectangular slots (Nedderman 1992, Ch. 10): C for the discharge, k for the
# empty annulus; the bulk packing of a flowing bed of monodisperse beads.
BEVERLOO_C = (0.95, 1.1)
BEVERLOO_K = (1.4, 1.5)
FLOWING_PACKING = (0.58, 0.62)


def beverloo_slot_rate(*, density: float, packing: float, gravity: float, slit_width: float, slit_length: float,
                       diameter: float, c: float = 1.03, k: float = 1.5, periodic: bool = False) -> float:
    """W = C rho_b sqrt(g) (L - k D)(b - k D)^1.5 in kg/s (Beverloo's law for a slot of width b and length L between
    end walls); `periodic`: a slot periodic along L, no ends, W = C rho_b sqrt(g) L (b - k D)^1.5."""
    free_length = slit_length if periodic else slit_length - k * diameter
    if slit_width <= k * diameter or free_length <= 0.0:
        raise ValueError(f"a slit {slit_width:g} x {slit_length:g} m is narrower than k D = {k * diameter:g} m: "
                         "Beverloo's law does not apply")
    return c * packing * density * math.sqrt(gravity) * free_length * (slit_width - k * diameter) ** 1.5


def beverloo_band(*, density: float, gravity: float, slit_width: float, slit_length: float,
                  diameter: float, periodic: bool = False) -> tuple[float, float]:
    """(lowest, highest) Beverloo rate over the constants' published ranges (C, k, packing), kg/s."""
    rates = [beverloo_slot_rate(density=density, packing=phi, gravity=gravity, slit_width=slit_width,
                                slit_length=slit_length, diameter=diameter, c=c, k=k, periodic=periodic)
             for c in BEVERLOO_C for k in BEVERLOO_K for phi in FLOWING_PACKING]
    return min(rates), max(rates)


SURFACE = "surface"   # RUN.drain.json's `height_measure`: heights are the bed's surface (comparison/surface.py)


@dataclass(frozen=True)
class Drain:
    """The draining hopper's result: the windows, the plateau rate above the critical height, and that height."""
    history: pd.DataFrame      # time, mass_flow_rate, bed_height (surface), bed_top (0.99 quantile), smoothed_rate
    plateau_rate: float        # kg/s, mean over the windows above the critical height
    plateau_err: float         # standard error of that mean (windows as independent samples)
    critical_height: float     # m: the lowest bed surface above which every window is on the plateau
    slope: float               # d(rate)/d(H) over the plateau windows, kg/s per m (about 0 when H does not matter)
    tolerance: float           # relative band around the plateau
    critical_top: float = math.nan   # m: the same critical window's bead tops (bed_top), where the history has them


def drain_geometry(scene) -> tuple[float, float]:
    """(floor, cross_section) of a scene's draining bed: the hopper plates' top (m; below it the section narrows)
    and the channel's section above it, 2W times the plates' extent in z (m^2)."""
    h = scene.hopper
    return (hopper_top(h.y, h.half_width, h.slit, h.angle),
            2.0 * h.half_width * float(h.z_range[1] - h.z_range[0]))


def drain_analysis(traj: Trajectory, slit_y: float, *, cross_section: float, floor: float | None = None,
                   window: float = 0.2, t_start: float = 0.2, tolerance: float = 0.05,
                   bed_quantile: float = 0.99) -> Drain:
    """Rate against bed height (the surface above `floor` over a channel of `cross_section`: `drain_geometry`);
    plateau = median of the upper half of the heights; critical height = the lowest height above which the
    smoothed rate (three-window running median) stays within `tolerance` of it. Windows whose surface falls below
    `floor` are left out (the bed is inside the hopper: the layers' section narrows there).

    `t_start` skips the opening transient (the slit opens at t = 0 and the flow takes a moment to set in).
    """
    history = mass_flow_history(traj, slit_y, window=window, cross_section=cross_section, floor=floor,
                                bed_quantile=bed_quantile)
    history = history[(history["time"] >= t_start) & np.isfinite(history["bed_height"])].reset_index(drop=True)
    if len(history) < 6:
        raise ValueError(f"only {len(history)} windows of {window:g} s after t = {t_start:g} s with a bed surface "
                         "above the hopper plates: run longer or use a shorter window")
    return drain_of_history(history, tolerance=tolerance)


def drain_of_history(history: pd.DataFrame, *, tolerance: float = 0.05) -> Drain:
    """The plateau and critical height of a history (time, mass_flow_rate, bed_height[, bed_top]: `drain_analysis`'s
    windows, or the RUN.drain.csv `granval drain` writes), as `drain_analysis` finds them; `critical_top` is the
    critical window's bed_top (NaN without that column)."""
    columns = ["time", "mass_flow_rate", "bed_height"] + (["bed_top"] if "bed_top" in history else [])
    history = history[columns].reset_index(drop=True)
    history["smoothed_rate"] = history["mass_flow_rate"].rolling(3, center=True, min_periods=1).median()
    by_height = history.sort_values("bed_height", ascending=False)
    upper = by_height["bed_height"] >= by_height["bed_height"].median()
    plateau = float(by_height.loc[upper, "smoothed_rate"].median())
    on = np.abs(by_height["smoothed_rate"].to_numpy() / plateau - 1.0) <= tolerance
    # walk down from the tallest bed: the critical height is the last window before the first one off the plateau
    first_off = int(np.argmin(on)) if not on.all() else len(on)
    kept = by_height.iloc[:max(first_off, 2)]
    critical = float(kept["bed_height"].iloc[-1])
    rates = kept["mass_flow_rate"].to_numpy()
    heights = kept["bed_height"].to_numpy()
    slope = float(np.polyfit(heights, rates, 1)[0]) if np.ptp(heights) > 0 else 0.0
    return Drain(history=history, plateau_rate=float(rates.mean()),
                 plateau_err=float(rates.std(ddof=1) / math.sqrt(len(rates))) if len(rates) > 1 else math.nan,
                 critical_height=critical, slope=slope, tolerance=tolerance,
                 critical_top=float(kept["bed_top"].iloc[-1]) if "bed_top" in kept else math.nan)


def drain_summary(drain: Drain, *, band: tuple[float, float], paper_rate: float | None, scene_name: str,
                  angle: float, run: str = "") -> dict:
    """The result as RUN.drain.json keeps it (JSON-ready), for the reports that set a bed beside its critical height:
    the plateau, the critical height and the tallest bed the drain started from (it places H_c only below that).
    Heights are the bed's surface above the slit (`height_measure` "surface": half the bulk volume fraction,
    comparison/surface.py, the measure of the flowing beds set beside it); `critical_top` and `tallest_bed_top` are
    the same windows' 0.99 quantile of the bead tops."""
    heights = drain.history["bed_height"]
    tops = drain.history["bed_top"] if "bed_top" in drain.history else pd.Series([math.nan])
    return dict(run=run, scene=scene_name, angle=float(angle), critical_height=drain.critical_height,
                height_measure=SURFACE, critical_top=_finite_or_none(drain.critical_top),
                tallest_bed_height=float(heights.max()), lowest_bed_height=float(heights.min()),
                tallest_bed_top=_finite_or_none(float(tops.max())),
                plateau_rate=drain.plateau_rate, plateau_err=drain.plateau_err, slope=drain.slope,
                tolerance=drain.tolerance, windows=int(len(drain.history)), beverloo_low=float(band[0]),
                beverloo_high=float(band[1]), paper_rate=paper_rate)


def on_surface(summary: dict) -> bool:
    """Whether a RUN.drain.json measured its heights on the bed's surface (`height_measure`); one without it was
    written by an older granval drain, on the bead tops, and stands beside no surface."""
    return summary.get("height_measure") == SURFACE


def _finite_or_none(value: float) -> float | None:
    return float(value) if value is not None and math.isfinite(value) else None


def drain_figure(drain: Drain, *, band: tuple[float, float] | None = None, paper_rate: float | None = None,
                 title: str = "", out=None):
    """Mass flow rate against bed height (the paper's Section 3.2 test): windows, plateau, critical height, the
    Beverloo band and, where the geometry is the paper's, its Eq. 19 rate."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    h = drain.history
    fig, ax = plt.subplots(figsize=(6.4, 4.2), constrained_layout=True)
    ax.plot(h["bed_height"], h["mass_flow_rate"], "o", color="tab:blue", alpha=0.45, ms=4, label="window")
    ax.plot(h["bed_height"], h["smoothed_rate"], "-", color="tab:blue", lw=1.5, label="running median")
    ax.axhline(drain.plateau_rate, color="k", lw=1.2,
               label=f"plateau {drain.plateau_rate * 1e3:.1f} $\\pm$ {drain.plateau_err * 1e3:.1f} g/s")
    ax.axhspan(drain.plateau_rate * (1 - drain.tolerance), drain.plateau_rate * (1 + drain.tolerance),
               color="k", alpha=0.06)
    ax.axvline(drain.critical_height, color="tab:red", ls="--", lw=1.2,
               label=f"critical height {drain.critical_height * 100:.1f} cm"
               + (f" (bead tops {drain.critical_top * 100:.1f} cm)" if math.isfinite(drain.critical_top) else ""))
    if band is not None:
        ax.axhspan(*band, color="tab:green", alpha=0.18,
                   label=f"Beverloo {band[0] * 1e3:.0f}-{band[1] * 1e3:.0f} g/s")
    if paper_rate is not None:
        ax.axhline(paper_rate, color="tab:purple", ls=":", lw=1.5,
                   label=f"paper's DEM, Eq. 19 with A = 0.149 kg/s: {paper_rate * 1e3:.0f} g/s")
    ax.set_xlabel("bed surface above the slit $H$ (m; half the bulk volume fraction)")
    ax.set_ylim(bottom=0.0)
    return _finish(fig, ax, title, out, legend="lower right")


# --- Eq. 19: the hopper angle (Rose & Tanaka 1959) -------------------------------------------------------------

ROSE_TANAKA_EXPONENT = -0.35
PAPER_A = 0.149            # kg/s: the paper's fit of Eq. 19 (slit 1.3 cm x 2.18 cm, 3 mm glass beads, mu = 0.092)
PAPER_SLIT = (0.013, 0.0218, 0.003)   # slit width, slit length (channel depth), bead diameter, m


def rose_tanaka_factor(alpha_deg) -> np.ndarray:
    """[tan(90 deg - alpha)]^-0.35, the angle dependence of Eq. 19."""
    return np.tan(np.radians(90.0 - np.asarray(alpha_deg, float))) ** ROSE_TANAKA_EXPONENT


def rose_tanaka_fit(alpha_deg, rate, *, fit_largest: int = 2) -> float:
    """A of Eq. 19, m-dot = A [tan(90 deg - alpha)]^-0.35, least squares on the `fit_largest` largest angles (the
    paper fits its two largest: the relation holds in the mass-flow regime, alpha >~ 45 deg)."""
    alpha, rate = np.asarray(alpha_deg, float), np.asarray(rate, float)
    if len(alpha) < fit_largest:
        raise ValueError(f"{len(alpha)} angles given; the fit takes the {fit_largest} largest")
    keep = np.argsort(alpha)[-fit_largest:]
    f = rose_tanaka_factor(alpha[keep])
    return float((f * rate[keep]).sum() / (f * f).sum())


def rose_tanaka_figure(alpha_deg, rate, err, a: float, *, title: str = "", out=None):
    """Fig. 2 of the paper: m-dot against alpha, with Eq. 19 fitted to the largest angles."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6.0, 4.0), constrained_layout=True)
    ax.errorbar(alpha_deg, rate, yerr=err, fmt="o", color="tab:blue", capsize=3, label="DEM (this tool)")
    grid = np.linspace(min(alpha_deg) - 3.0, max(alpha_deg) + 3.0, 100)
    ax.plot(grid, a * rose_tanaka_factor(grid), "--", color="tab:red",
            label=f"Eq. 19, A = {a * 1e3:.1f} g/s (fit to the two largest alpha)")
    ax.set_xlabel(r"hopper angle $\alpha$ (deg)")
    return _finish(fig, ax, title, out)


def _finish(fig, ax, title: str, out, legend: str = "best"):
    """The rate axis, grid, legend and title of a drain figure; saved (and closed) when `out` is given."""
    ax.set_ylabel(r"mass flow rate $\dot m$ (kg/s)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc=legend)
    if title:
        ax.set_title(title, fontsize=10)
    if out is not None:
        import matplotlib.pyplot as plt

        from granval.integrity import written_whole
        with written_whole(out, keep_suffix=True) as partial:
            fig.savefig(partial, dpi=130)
        plt.close(fig)
    return fig


def expected_rates(scene, diameter: float) -> tuple[tuple[float, float], float | None]:
    """(Beverloo band, the paper's Eq. 19 rate or None) for a scene's slit: width from [hopper], length from the
    hopper plates' extent in z (the plates are the scene's last two segments), with no end correction where the box
    is periodic in z (no end walls); the paper's rate only where the slit and beads are the paper's (its A belongs
    to that channel)."""
    plate = scene.segments[-1]
    z = [plate.corner[2] + a * plate.edge1[2] + b * plate.edge2[2] for a in (0, 1) for b in (0, 1)]
    width, length = scene.hopper.slit, max(z) - min(z)
    periodic = scene.box is not None and bool(scene.box.periodic[2])
    band = beverloo_band(density=scene.material.density, gravity=float(np.linalg.norm(scene.gravity)),
                         slit_width=width, slit_length=length, diameter=diameter, periodic=periodic)
    paper = None
    if np.allclose((width, length, diameter), PAPER_SLIT, rtol=0.02):
        paper = PAPER_A * float(rose_tanaka_factor(scene.hopper.angle))
    return band, paper
