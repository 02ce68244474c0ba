"""The Section 4 report: one curtain run's statistics (comparison/curtain.py) next to the paper's statements and the
experiment's (Wagner et al. 2012 as the paper quotes it), with the preset, how it scales to the paper's run, and the
run's cost. One self-contained HTML file (reports/html.py's style and helpers); the PDF is printed from it.
"""
from __future__ import annotations

import datetime
from pathlib import Path

import numpy as np
import pandas as pd

from granval import __version__
from granval.comparison.drain import on_surface
from granval.reports.html import STYLE, _esc, _figure, _num, _scene_pictures, _table, provenance, write_page

MM = 1e3
# The paper's run (Section 4.1-4.2) and its statements (Section 4.3), and the experiment as the paper quotes it.
PAPER_RUN = dict(free_particles=1.5e6, normal_stiffness=32.0, steps_per_collision=15.0, half_width=0.0089,
                 slit=0.0032, angle=60.0, depth_diameters=10.0, curtain_length=0.0762, diameter=115.5e-6)
PAPER = dict(beta_exit=0.60, beta_midpoint=0.43, width_midpoint=0.004, midpoint_y=-0.0381, gaussian_y=-0.0193)
EXPERIMENT = dict(beta=0.21, beta_err=0.02, width_midpoint=0.002, flow_ratio=0.5)
UNIFORM_SHAPE = 1.47   # FWHM / (2.355 sigma) of a top-hat profile; a Gaussian's is 1

CAPTIONS = {
    "curtain-fig6": "Volume fraction beta against x at heights below the slit (the paper's Fig. 6); error bars are "
                    "block standard errors. Dotted: the paper's ~60 % just below the slit.",
    "curtain-fig7": "Mean velocities <u> (a) and <v> (b) on the 2 D x 10 D grid (the paper's Fig. 7); blank bins hold "
                    "fewer than 10 velocity samples.",
    "curtain-fig8": "Fluctuation velocities u' (a) and v' (b) on the same grid (the paper's Fig. 8).",
    "curtain-width": "(a) the curtain's width from edge to edge (full width of beta(x) at 1/10 of its peak; dashed: "
                     "the FWHM) and (b) its centreline beta against y, with the paper's and the experiment's values "
                     "at the curtain's midpoint, drawn only where a whole row of the domain holds y = -38.1 mm.",
    "curtain-fig9": "Volume fraction beta against x for several k_n at a periodic depth of 3 D (the paper's Fig. 9), at "
                    "the whole row holding y = -38.1 mm, else the lowest whole row of the domain (the title says "
                    "which).",
    "curtain-fig10": "(a) Percent errors of m-dot, <v> and beta just below the hopper exit of the smooth channel at "
                     "alpha = 60 deg, N = 15 runs against the resolved reference (the paper's Fig. 10; bars: one "
                     "standard error, reference and run propagated); faint markers: the paper's values at its softest "
                     "k_n. (b) The warm run time of each run (one thread, the JIT compile apart).",
    "curtain-fig11": "The curtain's beta(x) scaled by the measured errors of the softest N = 15 run under free fall "
                     "(the paper's Fig. 11; dotted: the unscaled profiles of Fig. 6), and the experiment's band.",
}
PAPER_SOFT = dict(mass_flow_rate=1.0, beta=0.38, v_mean=0.27, beta_exit_softest=0.60)   # Section 4.3
PAPER_CRITICAL_HEIGHT = 0.2    # m: above it the paper's m-dot no longer depends on the bed height (Section 3.2)
FEED_HEIGHTS = 4.0             # Section 4.1: the curtain's feed bed H >= 4 (2W) (71.2 mm), from the channel's H_c


def _row_at(stats: dict, paper_y: float) -> dict | None:
    """The whole grid row holding the paper's height paper_y below the slit, or None where the domain does not
    reach it (below the box, or only in the partial row at its bottom edge: comparison/curtain.py row_at)."""
    from granval.comparison.curtain import row_at
    return row_at(stats["rows"], stats["setting"]["slit_y"] + paper_y)


def _whole(stats: dict) -> pd.DataFrame:
    """The grid's whole rows (a partial row at the box's bottom edge left out), top first."""
    rows = pd.DataFrame(stats["rows"])
    return rows[~rows["partial"].astype(bool)] if "partial" in rows else rows


def _ends(stats: dict) -> tuple[dict, dict]:
    rows = _whole(stats)
    return rows.iloc[0].to_dict(), rows.iloc[-1].to_dict()   # top (just below the slit), lowest whole row


def _where(row: dict, slit_y: float) -> str:
    return f"row at y = {(row['y'] - slit_y) * MM:.2f} mm"


def _not_reached(stats: dict, paper_y: float) -> str:
    low = _ends(stats)[1]
    return (f"not reached: y = {paper_y * MM:.1f} mm lies below this domain's whole rows (the lowest is at "
            f"{(low['y'] - stats['setting']['slit_y']) * MM:.2f} mm)")


def _edge_width(row: dict) -> float:
    return row.get("edge_width", np.nan)


def claims(stats: dict) -> list[list[str]]:
    """Each of the paper's Section 4 statements, the experiment's value, and this run's number beside them at the
    same height only: where the domain does not reach a height, the cell says "not reached"."""
    slit = stats["setting"]["slit_y"]
    top, low = _ends(stats)
    out = [["&beta; just below the slit (centreline)", "&asymp; 60 %, nearly uniform across the curtain", "&ndash;",
            f"{100 * top['beta_centre']:.1f} %, shape {top['shape']:.2f} ({_where(top, slit)})"]]
    gauss = _row_at(stats, PAPER["gaussian_y"])
    out.append(["shape of &beta;(x) (FWHM / 2.355&sigma;: 1 Gaussian, 1.47 uniform)",
                "Gaussian-like by y = -19.3 mm", "&ndash;",
                f"{gauss['shape']:.2f} ({_where(gauss, slit)})" if gauss else _not_reached(stats, PAPER["gaussian_y"])])
    mid = _row_at(stats, PAPER["midpoint_y"])
    out.append(["centreline &beta; at the midpoint (y = -38.1 mm)", "43 %",
                f"{100 * EXPERIMENT['beta']:.0f} &plusmn; {100 * EXPERIMENT['beta_err']:.0f} %",
                f"{100 * mid['beta_centre']:.1f} % ({_where(mid, slit)})" if mid
                else _not_reached(stats, PAPER["midpoint_y"])])
    out.append(["curtain width at the midpoint, edge to edge (full width at 1/10 of the peak &beta;)",
                "&asymp; 4 mm (read off Fig. 6)", "2 mm (the curtain's observed width)",
                f"{_num(_edge_width(mid) * MM, '{:.2f}')} mm (FWHM {_num(mid['width'] * MM, '{:.2f}')} mm; "
                f"{_where(mid, slit)})" if mid else _not_reached(stats, PAPER["midpoint_y"])])
    flow = stats["flow"]
    out.append(["mass flow rate through the slit", "not given (the experiment's is about half of it)",
                "about half the paper's simulated rate",
                f"{flow['rate']:.4g} &plusmn; {flow['err']:.2g} kg/s ({flow['per_depth']:.4g} kg/s per m of depth)"
                + _supply(flow)])
    fall = (low["u_std"] ** 2 + low["v_std"] ** 2) ** 0.5 / (top["u_std"] ** 2 + top["v_std"] ** 2) ** 0.5 \
        if np.isfinite(top["u_std"]) and np.isfinite(low["u_std"]) else np.nan
    out.append(["fluctuations", "confined near the exit, decaying quickly as the particles fall", "&ndash;",
                f"(u&prime;&sup2; + v&prime;&sup2;)<sup>1/2</sup> of the lowest whole row ({_where(low, slit)}) is "
                f"{_num(fall, '{:.2f}')} of the top row's (u&prime; {_num(top['u_std'], '{:.3g}')} &rarr; "
                f"{_num(low['u_std'], '{:.3g}')} m/s, v&prime; {_num(top['v_std'], '{:.3g}')} &rarr; "
                f"{_num(low['v_std'], '{:.3g}')} m/s)"])
    return out


STARVED = 0.05   # the bed holds less than this share of the beads at some time: the loop, not the hopper, sets m-dot


def _supply(flow: dict) -> str:
    """What sets m-dot: passages per bead and the bed's share of the beads (comparison/curtain.py inventory)."""
    if "passages_per_bead" not in flow:
        return ""
    starved = flow["bed_share_min"] < STARVED
    return (f"; {flow['passages_per_bead']:.3f} passages per bead, the bed in the hopper holding "
            f"{100 * flow['bed_share']:.0f} % of the beads on average (at least {100 * flow['bed_share_min']:.0f} %)"
            + (f": <b>the bed runs empty during the window (under {100 * STARVED:.0f} % of the beads): from then on "
               "the periodic loop, not the hopper's discharge, sets the rate</b>" if starved else ""))


def findings(stats: dict) -> str:
    """The sentences under the table: each reference against this run at its own height, by how much they agree or
    not; heights the domain does not reach are named and given no number."""
    slit, out = stats["setting"]["slit_y"], []
    top = _ends(stats)[0]
    exit_gap = 100 * (top["beta_centre"] - PAPER["beta_exit"])
    out.append(f"Just below the slit ({_where(top, slit)}) the centreline &beta; is {100 * top['beta_centre']:.1f} %, "
               f"{abs(exit_gap):.1f} points {'below' if exit_gap < 0 else 'above'} the paper's &asymp; 60 %.")
    gauss = _row_at(stats, PAPER["gaussian_y"])
    if gauss:
        kind = ("Gaussian-like, as the paper says" if gauss["shape"] < 0.5 * (1.0 + UNIFORM_SHAPE) else
                "nearer a uniform profile than a Gaussian, unlike the paper's")
        out.append(f"At y = -19.3 mm the shape factor is {gauss['shape']:.2f} (1 Gaussian, 1.47 uniform): {kind}.")
    mid = _row_at(stats, PAPER["midpoint_y"])
    if mid is None:
        out.append("This domain does not reach the curtain's midpoint, y = -38.1 mm, where the paper's 43 % and "
                   "about 4 mm and the experiment's 21 &plusmn; 2 % and 2 mm were taken: no number of this run stands "
                   "beside them.")
    else:
        beta, exp, err = 100 * mid["beta_centre"], 100 * EXPERIMENT["beta"], 100 * EXPERIMENT["beta_err"]
        paper = 100 * PAPER["beta_midpoint"]
        in_band = abs(beta - exp) <= err
        out.append(f"At y = -38.1 mm the centreline &beta; is {beta:.1f} %: {abs(beta - paper):.1f} points "
                   f"{'below' if beta < paper else 'above'} the paper's 43 % ({beta / paper:.2f} of it), and "
                   + ("inside the experiment's 21 &plusmn; 2 %." if in_band else
                      f"{abs(beta - exp):.1f} points {'below' if beta < exp else 'above'} the experiment's 21 % "
                      f"({abs(beta - exp) / err:.1f} times its &plusmn; 2 %)."))
        width = _edge_width(mid) * MM
        out.append(f"Its edge-to-edge width is {width:.2f} mm: {width / (PAPER['width_midpoint'] * MM):.2f} of the "
                   f"paper's &asymp; 4 mm and {width / (EXPERIMENT['width_midpoint'] * MM):.2f} of the experiment's "
                   "2 mm.")
    return "<p>" + " ".join(out) + "</p>"


def scale_table(stats: dict) -> str:
    """This preset against the paper's run: particles, k_n, N, domain; with the ratio."""
    s = stats["scale"]
    items = [("free particles", s["free_particles"], PAPER_RUN["free_particles"], 1, "{:.4g}"),
             ("k<sub>n</sub> (N/m)", s["normal_stiffness"], PAPER_RUN["normal_stiffness"], 1, "{:.4g}"),
             ("N (steps per collision)", s["steps_per_collision"], PAPER_RUN["steps_per_collision"], 1, "{:.4g}"),
             ("hopper width 2W (mm)", 2 * s["half_width"], 2 * PAPER_RUN["half_width"], MM, "{:.3g}"),
             ("slit (mm)", s["slit"], PAPER_RUN["slit"], MM, "{:.3g}"),
             ("slit in D", s["slit"] / s["diameter"], PAPER_RUN["slit"] / PAPER_RUN["diameter"], 1, "{:.3g}"),
             ("&alpha; (deg)", s["angle"], PAPER_RUN["angle"], 1, "{:.3g}"),
             ("periodic depth in D", s["depth_diameters"], PAPER_RUN["depth_diameters"], 1, "{:.3g}"),
             ("curtain length below the slit (mm)", s["curtain_length"], PAPER_RUN["curtain_length"], MM, "{:.3g}"),
             ("mean diameter D (&mu;m)", s["diameter"], PAPER_RUN["diameter"], 1e6, "{:.4g}")]
    rows = [[name, _num(ours * unit, fmt), _num(paper * unit, fmt), _num(ours / paper, "{:.3g}")]
            for name, ours, paper, unit, fmt in items]
    return _table(["", "this run", "the paper", "ratio"], rows)


def _scale_note(stats: dict) -> str:
    s = stats["scale"]
    paper_hopper = (abs(s["half_width"] - PAPER_RUN["half_width"]) < 1e-9 and abs(s["slit"] - PAPER_RUN["slit"]) < 1e-9
                    and s["curtain_length"] >= PAPER_RUN["curtain_length"] - 1e-9)
    if paper_hopper:
        return ("It keeps the paper's hopper, slit, angle, beads, k<sub>n</sub> and N and the whole 76.2 mm of "
                f"curtain, in a periodic depth of {s['depth_diameters']:.3g} D (the paper's Fig. 9 slab; its Figs. 6-8 "
                "are at 10 D, and Section 3.4 finds u' and v' depend on the depth below 10 D).")
    return ("The small presets shrink the hopper and the curtain below it, keeping the beads, their stiffness and N; "
            "their numbers show the code path and the trends (beta falling and the curtain thinning as it falls), "
            "not the paper's values.")


# the one bed height every comparison with a critical height uses (the curtain's bed, Fig. 10's channel and the
# drains that measure H_c), stated once in the report
BED_HEIGHT_NOTE = ("Bed height, for the curtain's bed, Fig. 10's channel and granval drain's H<sub>c</sub> alike: the "
                   "bed's surface, where the beads' volume fraction in layers one D thick across the open width (here "
                   "between the plates, then the side walls; in the channel and the drains above the plates), going "
                   "up, first falls below half the bed's bulk value (here {bulk}; comparison/surface.py). The "
                   "bead tops stand a few D higher; granval drain keeps their 0.99 quantile beside its H<sub>c</sub> "
                   "(critical_top).")
OLDER_DRAIN = ("not measured on the bed's surface (the drain result given was written by an older granval drain, on "
               "the bead tops: granval drain RUN measures it again)")


def _curtain_critical(drain: dict | None, stats: dict) -> tuple[float, str]:
    """(H_c in m or nan, what to say of it): the critical height `granval drain` measured on the curtain's hopper
    drained without recycling (RUN.drain.json of scenes/curtain_drain.toml), where it drained this run's hopper
    (alpha, 2W and slit), else nan and why not."""
    s = stats["scale"]
    if drain is None:
        return np.nan, ("not measured (no draining-hopper result for this hopper: make curtain-drain PRESET=slab "
                        "runs scenes/curtain_drain.toml and granval drain measures it)")
    same = [(key, name, unit) for key, name, unit in (("angle", "&alpha;", 1.0), ("half_width", "W", MM),
                                                       ("slit", "the slit", MM))]
    if any(key not in drain for key, _, _ in same):
        return np.nan, ("not measured for this hopper (the drain result given records no "
                        + ", ".join(name for key, name, _ in same if key not in drain) + ")")
    differ = [f"{name} {float(drain[key]) * unit:g} against {float(s[key]) * unit:g}" for key, name, unit in same
              if abs(float(drain[key]) - float(s[key])) > 1e-6 * max(1.0, abs(float(s[key])))]
    if differ:
        return np.nan, "not measured for this hopper (the drained one differs: " + "; ".join(differ) + ")"
    if not on_surface(drain):
        return np.nan, OLDER_DRAIN
    h = float(drain["critical_height"])
    scene = f"scenes/{drain['scene']}.toml" if drain.get("scene") else "the draining hopper"
    return h, (f"{h * MM:.1f} mm, measured by granval drain on this hopper drained without recycling ({scene}; its "
               f"bed drained from {float(drain['tallest_bed_height']) * MM:.1f} mm, so it places H<sub>c</sub> only "
               "below that; "
               f"plateau {float(drain['plateau_rate']):.4g} kg/s)")


def bed_section(stats: dict, drain: dict | None = None) -> str:
    """The bed above the plates over the averaging window (comparison/curtain.py `bed_height`) beside the critical
    height of this hopper (`drain`: RUN.drain.json of scenes/curtain_drain.toml, or "not measured") and the paper's
    feed height H >= 4 (2W) (Section 4.1): a bed above H_c is one whose discharge no longer depends on its height."""
    bed, s = stats.get("bed"), stats["scale"]
    h_c, said = _curtain_critical(drain, stats)
    feed = FEED_HEIGHTS * 2 * s["half_width"]
    if not bed or not np.isfinite(bed.get("height_low", np.nan)):
        return ("<p class=note>The run's statistics record no bed height (make curtain-stats writes it); the "
                f"critical height of this hopper is {said}. " + BED_HEIGHT_NOTE.format(bulk="not measured") + "</p>")
    low, mean, high = (float(bed[k]) for k in ("height_low", "height", "height_high"))
    versus = ("" if not np.isfinite(h_c) else
              (" above" if low > h_c else " <b>not above</b>") + f" the H<sub>c</sub> measured for this hopper and")
    empty = (f" In {bed['empty_frames']} of its {bed['frames']} frames the hopper held no bed (height 0)."
             if bed.get("empty_frames") else "")
    if bed.get("at_top"):
        empty += (f" In {bed['at_top']} of its {bed['frames']} frames the bed reached the drag zone's lower edge "
                  "(read there: a lower bound).")
    rows = [["bed surface above the slit, lowest frame of the window", _num(low * MM, "{:.1f}")],
            ["bed surface above the slit, mean over the window", _num(mean * MM, "{:.1f}")],
            ["bed surface above the slit, highest frame", _num(high * MM, "{:.1f}")],
            [f"critical height H<sub>c</sub> of this hopper at &alpha; = {s['angle']:g} deg (granval drain)",
             _num(h_c * MM, "{:.1f}") if np.isfinite(h_c) else "not measured"],
            [f"the paper's feed bed, H &ge; 4 (2W) (Section 4.1; {FEED_HEIGHTS * 2 * PAPER_RUN['half_width'] * MM:.1f} "
             "mm for its hopper)", _num(feed * MM, "{:.1f}")]]
    return (f"<p>Over the averaging window the bed stood {low * MM:.1f} to {high * MM:.1f} mm above the slit (mean "
            f"{mean * MM:.1f} mm),{versus} " + ("above" if low > feed else "<b>not above</b>")
            + f" the paper's H &ge; 4 (2W) = {feed * MM:.1f} mm for this hopper. The critical height of this hopper "
            f"is {said}.{empty}</p>" + _table(["height", "mm"], rows)
            + "<p class=note>" + BED_HEIGHT_NOTE.format(bulk=f"{100 * float(bed['bulk_fraction']):.0f} %") + "</p>")


def cost(stats: dict) -> str:
    i = stats["info"]
    wall, steps, speed = i.get("run_seconds", i.get("wall_s")), i.get("steps"), i.get("particle_steps_per_s")
    paper_steps = PAPER_RUN["free_particles"] * (1.0 / float(i["dt"])) if i.get("dt") else np.nan
    if i.get("engine") == "liggghts":
        clock = (f"LIGGGHTS' own loop time on {_num(i.get('ranks', 1), '{:d}')} rank(s); the whole process took "
                 f"{_num(i.get('process_s'), '{:.1f}')} s")
    else:
        clock = (f"the engine's own clock for the time steps on one thread, compilation excluded: "
                 f"{_num(i.get('compile_seconds', i.get('setup_s')), '{:.2f}')} s of set-up and JIT compile")
    return (f"<p>The run: {_esc(i.get('engine', ''))} {_esc(i.get('engine_version', ''))}, {_num(steps, '{:d}')} "
            f"steps of dt = {_num(i.get('dt'), '{:.3g}')} s, <b>{_num(wall, '{:.1f}')} s</b> of warm run time "
            f"({clock}), {_num((speed or np.nan) / 1e6, '{:.2f}')} M particle-steps/s. The paper's run needs about "
            f"{paper_steps:.2g} particle-steps per simulated second at this dt: "
            f"{_num(paper_steps / speed / 3600 if speed else np.nan, '{:.3g}')} h per simulated second at this "
            "speed.</p>" + _bed(i))


def _bed(info: dict) -> str:
    """How the bed the run started from settled (Section 2.4: the slit opens on a bed at rest)."""
    if "settled_time" not in info:
        return ""
    return (f"<p>The bed settled with the slit closed for {_num(info['settled_time'], '{:.3g}')} s; fastest particle "
            f"{_num(info.get('settled_max_speed'), '{:.2e}')} m/s when the slit opened "
            f"({'at rest' if info.get('settled_at_rest') else 'NOT at rest'}).</p>")


def row_table(stats: dict) -> str:
    slit = stats["setting"]["slit_y"]
    rows = [[f"{(r['y'] - slit) * MM:.2f}" + (" (partial)" if r.get("partial") else ""),
             _num(100 * r["beta_centre"], "{:.1f}"), _num(100 * r["beta_max"], "{:.1f}"),
             _num(r["width"] * MM, "{:.2f}"), _num(r.get("edge_width", np.nan) * MM, "{:.2f}"),
             _num(r["shape"], "{:.2f}"),
             _num(r["v_mean"], "{:.3g}"), _num(r["u_std"], "{:.3g}"), _num(r["v_std"], "{:.3g}"),
             _num(int(r["samples"]), "{:d}")]
            for r in pd.DataFrame(stats["rows"]).to_dict(orient="records")]
    partial = [r for r in rows if r[0].endswith("(partial)")]
    note = ("<p class=note>A row marked partial is cut short by the box's bottom edge: it holds fewer samples "
            "than a whole row, so its width and shape are edge artefacts; the comparisons, Fig. 6's heights and "
            "Fig. 9 leave it out.</p>" if partial else "")
    return _table(["y (mm)", "centreline &beta; (%)", "peak &beta; (%)", "FWHM (mm)", "edge width (mm)", "shape",
                   "&lang;v&rang; (m/s)", "u&prime; (m/s)", "v&prime; (m/s)", "samples"], rows, left=0) + note


def _heights_note(stats: dict) -> str:
    st = stats["setting"]
    bottom = (st["y_range"][0] - st["slit_y"]) * MM
    if stats["heights_from"] == "paper":
        return ("<p>Fig. 6's heights are the paper's (y = 0 to -76.2 mm), each the whole grid row that contains it; "
                "a height only the partial bottom row holds is not reached.</p>")
    return (f"<p class=note>This run's domain ends {abs(bottom):.2g} mm below the slit, above most of the paper's "
            "heights (y = 0, -19.3, -38.1, -57.2, -76.2 mm; each lies below this domain where the table says not "
            "reached): Fig. 6 here shows beta at whole grid rows spread from the slit to the bottom (those of the "
            "paper's heights that fit are labelled with them). No number of this run stands beside a reference "
            "taken at another height.</p>")


def kn_section(runs: list[dict]) -> str:
    """Fig. 9's table: per k_n the row it is taken at, centreline beta, FWHM, sigma, m-dot and what sets it, cost;
    the sentences compare the stiffest and softest runs by sigma at that row, and say whether m-dot could move."""
    from granval.comparison.soft import kn_row
    if not runs:
        return "<p class=note>No k_n study in this report (make curtain builds it).</p>"
    ordered = sorted(runs, key=lambda r: r["scale"]["normal_stiffness"])
    rows, reached = [], True
    for r in ordered:
        row, hit = kn_row(r)
        reached &= hit
        f = r["flow"]
        rows.append([_num(r["scale"]["normal_stiffness"], "{:g}"), _num(r["scale"]["depth_diameters"], "{:.3g}"),
                     f"{(row['y'] - r['setting']['slit_y']) * MM:.2f}", _num(100 * row["beta_centre"], "{:.1f}"),
                     _num(row["width"] * MM, "{:.3f}"),
                     f"{_num(row['sigma'] * MM, '{:.3f}')} &plusmn; {_num(row['sigma_err'] * MM, '{:.3f}')}",
                     f"{f['rate']:.4g} &plusmn; {f['err']:.2g}", _num(f.get("passages_per_bead", np.nan), "{:.3f}"),
                     _num(100 * f.get("bed_share_min", np.nan), "{:.0f}"),
                     _num(r["info"].get("run_seconds"), "{:.1f}")])
    soft, stiff = kn_row(ordered[0])[0], kn_row(ordered[-1])[0]
    ratio = stiff["sigma"] / soft["sigma"] if soft["sigma"] else np.nan
    z = (soft["sigma"] - stiff["sigma"]) / np.hypot(soft["sigma_err"], stiff["sigma_err"])
    where = ("at y = -38.1 mm, the paper's height" if reached else
             "at the lowest whole row of this domain: it does not reach y = -38.1 mm, so this is no test of "
             "the paper's Fig. 9 at its height")
    trend = ("narrower" if z > 2 else "wider" if z < -2 else "no different within two standard errors")
    if reached:
        trend += (", as the paper says" if z > 2 else ", against the paper" if z < -2 else
                  ": this study does not resolve the paper's trend")
    return ("<p>The paper (Fig. 9, depth 3 D, y = -38.1 mm): <b>as k<sub>n</sub> is increased the curtain becomes "
            "narrower</b>; with the correct stiffness it might approach the experiment's 2 mm. This study, "
            f"{where}: the stiffest beads' curtain has {ratio:.3f} of the softest's width &sigma; (the difference "
            f"is {z:.1f} standard errors): {trend}.</p>" + _kn_flow(ordered)
            + _table(["k<sub>n</sub> (N/m)", "depth (D)", "row y (mm)", "centreline &beta; (%)", "FWHM (mm)",
                      "&sigma; (mm)", "m-dot (kg/s)", "passages per bead", "bed's share, least (%)",
                      "run time (s)"], rows, left=0))


def _kn_flow(ordered: list[dict]) -> str:
    """Whether the runs' m-dot can show k_n: not where the bed runs empty (the periodic loop then sets it)."""
    flows = [r["flow"] for r in ordered]
    if not all("bed_share_min" in f for f in flows):
        return ""
    starved = [f["bed_share_min"] < STARVED for f in flows]
    lo, hi = min(f["rate"] for f in flows), max(f["rate"] for f in flows)
    spread = f"m-dot spans {lo:.4g} to {hi:.4g} kg/s ({100 * (hi / lo - 1):.2f} %)"
    if any(starved):
        return (f"<p>{spread}. In {sum(starved)} of the {len(flows)} runs the bed in the hopper vanishes during the "
                f"window (less than {100 * STARVED:.0f} % of the beads at some time: the table's least share): every "
                "bead is then in the periodic loop and passes the slit about once per loop (the passages per bead), "
                "so m-dot is set, from then on, by the time of one loop (free fall, the box, the drag zone's terminal "
                "velocity), not by the hopper's discharge: it is no measure of how the discharge depends on "
                "k<sub>n</sub>.</p>")
    return (f"<p>{spread}; the bed holds at least {100 * min(f['bed_share_min'] for f in flows):.0f} % of the "
            "beads throughout, so m-dot is the hopper's discharge.</p>")


def _err(r, q) -> str:
    """A tag's error of q: value +- its standard error, and its 90 % interval where the table has it."""
    text = f"{r[q + '_error']:+.1f} &plusmn; {r[q + '_error_se']:.1f}"
    if f"{q}_error_lo" in r and np.isfinite(r[f"{q}_error_lo"]):
        text += f" [{r[q + '_error_lo']:+.1f}, {r[q + '_error_hi']:+.1f}]"
    return text


def _model_of(r) -> str:
    engine = str(r.get("engine", "numba") or "numba")
    tangential = str(r.get("tangential", "static") or "static")
    law = ", LIGGGHTS' law" if "law" in str(r.get("tag", "")) else ""
    rk2 = ", RK2" if _integrator_of(r) == "rk2" else ""
    return f"{'LIGGGHTS' if engine == 'liggghts' else 'Numba'}, {tangential}{law}{rk2}"


def _integrator_of(r) -> str:
    """A tag's integrator: the row's `integrator` where the table has one, else its tag's word (granval/matrix.py's
    rk2), else the scenes' velocity Verlet."""
    value = r.get("integrator")
    if isinstance(value, str) and value:
        return value
    return "rk2" if "rk2" in str(r.get("tag", "")).split("-") else "verlet"


def _rk2(runs: pd.DataFrame) -> pd.Series:
    """Which rows ran the paper's RK2 instead of the scenes' Verlet."""
    return runs.apply(lambda r: _integrator_of(r) == "rk2", axis=1) if len(runs) else pd.Series(False, index=runs.index)


def _runs_of(table: pd.DataFrame) -> pd.DataFrame:
    """The judged tags (not the references), the paper's model first, stiff to soft."""
    runs = table[~table["reference"]]
    if "model_reference" in runs:
        runs = runs[~runs["model_reference"].astype(bool)]
    return runs.sort_values("k_n", ascending=False)


def _paper_model(runs: pd.DataFrame) -> pd.DataFrame:
    """The runs of the paper's code and model (Numba, static Eq. 16, the paper's law), where the table says, with
    the scenes' integrator (Verlet, which the curtain runs with); the RK2 points are `_rk2_points`."""
    if "tangential" not in runs:
        return runs
    return runs[(runs["engine"] == "numba") & (runs["tangential"] == "static") & ~runs["tag"].str.contains("law")
                & ~_rk2(runs)]


def _versus(measured_lo: float, measured_hi: float, paper: float) -> str:
    if measured_lo <= paper <= measured_hi:
        return "agrees with the paper's"
    return "is below the paper's" if measured_hi < paper else "is above the paper's"


def soft_findings(table: pd.DataFrame | None, drain: dict | None = None) -> str:
    """Where Fig. 10's measurements and the paper's agree and disagree, in a few sentences (the report's first
    lines): the softest point's errors and exit beta against the paper's, LIGGGHTS' point, the replicas, and the
    bed against the critical height (`drain`: RUN.drain.json of the draining hopper, or None)."""
    if table is None or not len(table):
        return ""
    runs = _runs_of(table)
    paper_runs = _paper_model(runs)
    if not len(paper_runs):
        return ""
    ref, soft = table[table["reference"]].iloc[0], paper_runs.iloc[-1]
    replicas = int(ref.get("replicas", 1) or 1)

    def interval(q):
        lo, hi = soft.get(f"{q}_error_lo", np.nan), soft.get(f"{q}_error_hi", np.nan)
        if not np.isfinite(lo):      # a table without intervals: two standard errors
            lo, hi = soft[f"{q}_error"] - 2 * soft[f"{q}_error_se"], soft[f"{q}_error"] + 2 * soft[f"{q}_error_se"]
        return lo, hi
    said = []
    for q, name in (("mass_flow_rate", "m-dot"), ("v_mean", "&lang;v&rang;"), ("beta", "&beta;")):
        lo, hi = interval(q)
        said.append(f"{name} {soft[q + '_error']:+.1f} % [{lo:+.1f}, {hi:+.1f}] {_versus(lo, hi, 100 * PAPER_SOFT[q])} "
                    f"{100 * PAPER_SOFT[q]:+.0f} %")
    exit_beta = 100 * soft["beta"]
    lines = [f"<b>Fig. 10 measured</b> (k<sub>n</sub> = {soft['k_n']:g} N/m, N = {soft['N']:g}, the paper's static "
             f"model, against k<sub>n</sub> = {ref['k_n']:g} N/m, N = {ref['N']:g}; {int(ref['free_particles'])} "
             f"beads, {replicas} replica{'s' * (replicas > 1)} per setting): " + "; ".join(said)
             + f". The exit &beta; of the softest run is {exit_beta:.1f} % against the paper's "
             f"{100 * PAPER_SOFT['beta_exit_softest']:.0f} %."]
    if "tangential" in runs:
        stiff = runs[(runs["engine"] == "numba") & ~runs["tag"].str.contains("law") & (runs["k_n"] == ref["k_n"])
                     & (runs["N"] < ref["N"]) & ~_rk2(runs)]
        s, h = stiff[stiff["tangential"] == "static"], stiff[stiff["tangential"] == "history"]
        if len(s) and len(h):
            s, h = s.iloc[0], h.iloc[0]
            q = "mass_flow_rate"
            d, sd = abs(s[q + "_error"]) - abs(h[q + "_error"]), np.hypot(s[q + "_error_se"], h[q + "_error_se"])
            judged = ("the static model's first-order discretisation of Eq. 16 carries the larger resolution error"
                      if d > 1.645 * sd else "the history model carries the larger resolution error"
                      if d < -1.645 * sd else "the two models' resolution errors do not differ beyond their noise")
            lines.append(f"At the reference's k<sub>n</sub> with N = {s['N']:g} (the time step alone) the static "
                         f"model's m-dot is off by {_err(s, q)} %, the history model's by {_err(h, q)} %: {judged} "
                         "(the two models side by side below).")
    lines += rk2_sentences(runs)
    lines.append(critical_height_sentence(table, drain))
    lig = runs[runs["engine"] == "liggghts"] if "engine" in runs else runs.iloc[:0]
    if len(lig):
        r = lig.iloc[-1]
        point = runs[(runs["engine"] == "numba") & (runs["tangential"] == r["tangential"]) & (runs["k_n"] == r["k_n"])
                     & (runs["N"] == r["N"])]
        law, paper = point[point["tag"].str.contains("law")], point[~point["tag"].str.contains("law")]
        numba = "".join(f"; Numba{name} at the same point: {_err(p.iloc[0], 'mass_flow_rate')} %"
                        for name, p in ((" with LIGGGHTS' law (one law, two codes)", law),
                                        (f"'s {r['tangential']} model (the paper's law)", paper)) if len(p))
        lines.append(f"LIGGGHTS' {r['tangential']} model at k<sub>n</sub> = {r['k_n']:g} N/m, N = {r['N']:g} (against "
                     f"Numba's resolved {r['tangential']} reference): m-dot {_err(r, 'mass_flow_rate')} %{numba}.")
    if ref["k_n"] < 1e5 or ref["N"] < 50:
        lines.append(f"This preset's reference is not the paper's (k<sub>n</sub> = 10<sup>5</sup> N/m, N = 50): its "
                     "numbers check the code path and the sign of the effect, not the paper's magnitudes.")
    return "<p>" + " ".join(lines) + "</p>"


def rk2_sentences(runs: pd.DataFrame) -> list[str]:
    """Each RK2 point (the paper's integrator, Section 2.3) beside the Verlet run of the same engine, model, k_n and
    N, both against the Verlet reference: whether the integrator moves the error, m-dot's difference in units of
    its standard error (beyond 1.645: one-sided 5 %)."""
    if "tangential" not in runs or not len(runs):
        return []
    rk2, verlet = runs[_rk2(runs)], runs[~_rk2(runs)]
    out = []
    for _, r in rk2.sort_values("k_n", ascending=False).iterrows():
        same = verlet[(verlet["engine"] == r["engine"]) & (verlet["tangential"] == r["tangential"])
                      & (verlet["k_n"] == r["k_n"]) & (verlet["N"] == r["N"])
                      & (verlet["tag"].str.contains("law") == ("law" in str(r["tag"])))]
        said = (f"With the paper's integrator, RK2 (Section 2.3; these runs step with Verlet), the {r['tangential']} "
                f"model at k<sub>n</sub> = {r['k_n']:g} N/m, N = {r['N']:g} is off by m-dot "
                f"{_err(r, 'mass_flow_rate')} %, &lang;v&rang; {_err(r, 'v_mean')} %, &beta; {_err(r, 'beta')} %")
        if len(same):
            v, q = same.iloc[0], "mass_flow_rate"
            d, sd = abs(r[q + "_error"]) - abs(v[q + "_error"]), np.hypot(r[q + "_error_se"], v[q + "_error_se"])
            judged = ("RK2's m-dot error is the smaller" if d < -1.645 * sd else "RK2's m-dot error is the larger"
                      if d > 1.645 * sd else "the integrator does not move m-dot's error beyond the noise")
            said += f", against Verlet's m-dot {_err(v, q)} % at the same point: {judged}"
        out.append(said + ".")
    return out


def _measured_critical(drain: dict | None, angle: float) -> tuple[float, str]:
    """(H_c in m or nan, what to say of it): the drain's critical height where it drained a hopper at the
    ladder's alpha, else nan and why not."""
    if drain is None:
        return np.nan, "not measured (no draining-hopper result: make hopper-drain-a60 measures it)"
    if not np.isfinite(angle) or abs(float(drain["angle"]) - angle) > 0.5:
        return np.nan, (f"not measured at &alpha; = {angle:g} deg (the draining hopper given ran at "
                        f"{float(drain['angle']):g} deg)")
    if not on_surface(drain):
        return np.nan, OLDER_DRAIN
    h = float(drain["critical_height"])
    return h, (f"{100 * h:.1f} cm, measured by granval drain on the draining hopper at &alpha; = "
               f"{float(drain['angle']):g} deg (its bed drained from {100 * float(drain['tallest_bed_height']):.0f} "
               f"cm, so it places H<sub>c</sub> only below that; plateau {float(drain['plateau_rate']):.4g} kg/s)")


def _bed_surface(table: pd.DataFrame) -> tuple[pd.Series, pd.Series]:
    """(lowest frames, means) of the runs' bed surface (soft.py `bed_height`: `bed_low`, `bed_height`); empty
    where the table's exit statistics predate the surface (their bed height was a quantile of the bead tops)."""
    if "bed_low" not in table:
        return pd.Series(dtype=float), pd.Series(dtype=float)
    return table["bed_low"].dropna(), table.loc[table["bed_low"].notna(), "bed_height"].dropna()


def critical_height_sentence(table: pd.DataFrame, drain: dict | None) -> str:
    """The runs' bed surface (its lowest frame) beside the critical height measured on the same surface (`drain`,
    or "not measured") and the paper's about 0.2 m (Section 3.2): a bed above H_c is one whose m-dot no longer
    depends on its height."""
    lows, _ = _bed_surface(table)
    ref = table[table["reference"]].iloc[0]
    h_c, said = _measured_critical(drain, float(ref.get("angle", np.nan)))
    if not len(lows):
        return (f"The runs record no bed surface (exit statistics made before it was their bed height: make them "
                f"again); the critical height H<sub>c</sub> is {said}.")
    low = float(lows.min())
    measured = ("" if not np.isfinite(h_c) else
                (" above" if low > h_c else " <b>not above</b>") + " the measured H<sub>c</sub> and")
    return (f"The bed's surface (the bed height defined under \"The bed and the critical height\") stood at least "
            f"{100 * low:.0f} cm above the slit in every frame of every run,{measured} "
            + ("above" if low > PAPER_CRITICAL_HEIGHT else "<b>not above</b>")
            + f" the paper's critical height of about {100 * PAPER_CRITICAL_HEIGHT:.0f} cm (Section 3.2); the "
            f"critical height of this hopper is {said}.")


def critical_height_table(table: pd.DataFrame, drain: dict | None) -> str:
    """Bed height and critical heights side by side: the runs' bed surface (lowest frame and mean), H_c measured
    on the same surface (or "not measured"), the paper's."""
    lows, means = _bed_surface(table)
    ref = table[table["reference"]].iloc[0]
    h_c, said = _measured_critical(drain, float(ref.get("angle", np.nan)))
    rows = [["bed surface above the slit, lowest frame over the runs",
             _num(100 * lows.min(), "{:.1f}") if len(lows) else "not recorded"],
            ["bed surface above the slit, mean over the runs",
             _num(100 * means.mean(), "{:.1f}") if len(means) else "not recorded"],
            [f"critical height H<sub>c</sub> of this hopper at &alpha; = {float(ref.get('angle', np.nan)):g} deg "
             "(granval drain)", _num(100 * h_c, "{:.1f}") if np.isfinite(h_c) else "not measured"],
            ["the paper's critical height (Section 3.2, its channel)", f"&asymp; {100 * PAPER_CRITICAL_HEIGHT:.0f}"]]
    note = "" if np.isfinite(h_c) else f"<p class=note>H<sub>c</sub>: {said}.</p>"
    return _table(["height", "cm"], rows) + note


def resolved_section(resolved: pd.DataFrame | None) -> str:
    """resolved-n.csv of the softening study (Appendix A's window): per case, model, quantity and k_n the
    smallest N from which on the error's interval lies inside the Appendix A margin, or "not reached"."""
    if resolved is None or not len(resolved):
        return ("<p class=note>The N at which each model's error falls below the Appendix A margins: not measured "
                "here (make softening writes resolved-n.csv).</p>")
    lines, rows = [], []
    for (case, model), group in resolved.groupby(["case", "model"], sort=False):
        reached = group[group["within"] == "yes"]
        lines.append(f"{_esc(case)}, {_esc(model)}: {len(reached)} of {len(group)} (quantity, k<sub>n</sub>) "
                     "series inside their margin at some N tried")
        for _, r in group.iterrows():
            n = r["steps_per_collision"]
            rows.append([_esc(case), _esc(model), _esc(r["quantity"]), _num(float(r["normal_stiffness"]), "{:g}"),
                         f"N &ge; {float(n):g}" if r["within"] == "yes" else "not reached",
                         f"{float(r['error']):+.2f} [{float(r['ci_low']):+.2f}, {float(r['ci_high']):+.2f}] at "
                         f"N = {float(r['error_at']):g}", f"{float(r['margin']):.3g}", _esc(r["tried"]),
                         _esc(r["margin_origin"])])
    origins = set(resolved["margin_origin"])
    fallback = any(str(o).startswith("fallback") for o in origins)
    return (f"<p><b>Resolution against the Appendix A margins</b> (the softening study, in Appendix A's window): "
            "for each friction model, quantity and k<sub>n</sub>, the smallest N tried from which on the error's "
            "90 % interval against that model's resolved reference (k<sub>n</sub> = 10<sup>5</sup> N/m, N = 50) "
            "lies wholly inside the quantity's Appendix A margin, or \"not reached\". " + "; ".join(lines) + "."
            + (" Some margins are the explicit 5 % fallback (no agreement.csv margin for them), labelled in the "
               "table." if fallback else "") + "</p>"
            + _table(["case", "model", "quantity", "k<sub>n</sub> (N/m)", "inside the margin from",
                      "error (%) [90 %]", "margin (%)", "N tried", "margin from"], rows, left=3))


def resolution_table(table: pd.DataFrame) -> str:
    """The two friction models side by side at each k_n and N: each one's error against its own resolved
    reference, and their difference. At the reference's k_n the error is the time step's alone (N = 15 against 50):
    the static model's first-order discretisation of Eq. 16 against the history model's second order."""
    runs = _runs_of(table)
    if "tangential" not in runs:
        return ""
    numba = runs[(runs["engine"] == "numba") & ~runs["tag"].str.contains("law") & ~_rk2(runs)]
    pairs = []
    for (k_n, n), group in numba.groupby(["k_n", "N"], sort=False):
        s, h = group[group["tangential"] == "static"], group[group["tangential"] == "history"]
        if len(s) and len(h):
            pairs.append((k_n, n, s.iloc[0], h.iloc[0]))
    if not pairs:
        return ""
    rows = []
    for k_n, n, s, h in pairs:
        row = [_num(k_n, "{:g}"), _num(n, "{:g}")]
        for q in ("mass_flow_rate", "v_mean", "beta"):
            diff = s[q + "_error"] - h[q + "_error"]
            row += [_err(s, q), _err(h, q), f"{diff:+.1f} &plusmn; {np.hypot(s[q + '_error_se'], h[q + '_error_se']):.1f}"]
        rows.append(row)
    head = ["k<sub>n</sub> (N/m)", "N"] + [f"{name} {kind}" for name in ("m-dot", "&lang;v&rang;", "&beta;")
                                            for kind in ("static (%)", "history (%)", "static - history")]
    stiff = [p for p in pairs if p[0] == max(p[0] for p in pairs)][0]
    s, h = stiff[2], stiff[3]
    text = (f"<p>The two friction models' own resolution (each against its own resolved reference). At "
            f"k<sub>n</sub> = {stiff[0]:g} N/m the beads are as stiff as the reference's and only the time step differs "
            f"(N = {stiff[1]:g} against {table[table['reference']].iloc[0]['N']:g}): m-dot is off by "
            f"{s['mass_flow_rate_error']:+.1f} % with the static model (Eq. 16, first order in dt: the force flips with "
            f"v<sub>t</sub> at every step of a contact that should stick, docs/verification-benchmarks.md) and by "
            f"{h['mass_flow_rate_error']:+.1f} % with the history model (second order). That difference, "
            f"{s['mass_flow_rate_error'] - h['mass_flow_rate_error']:+.1f} points, is the part of a static-vs-history "
            "difference at this N that is the static model's discretisation, not the models' physics.</p>")
    return text + _table(head, rows, left=0)


def soft_section(table: pd.DataFrame | None, drain: dict | None = None, resolved: pd.DataFrame | None = None) -> str:
    """Fig. 10's table and what accuracy costs: errors against the reference, each run's time; the bed beside the
    critical height (`drain`), and each model's N within the Appendix A margins (`resolved`, resolved-n.csv)."""
    if table is None or not len(table):
        return ("<p class=note>No soft-particle study in this report (make curtain builds it).</p>"
                + (resolved_section(resolved) if resolved is not None else ""))
    ref = table[table["reference"]].iloc[0]
    runs = _runs_of(table)
    multi = "tangential" in table and (table["tangential"].nunique() > 1 or table["engine"].nunique() > 1)
    order = pd.concat([table[table["reference"]], table[~table["reference"]].sort_values(
        ["engine", "tangential", "k_n"] if multi else ["k_n"], ascending=[True, False, False] if multi else False)])
    rows = [([_model_of(r)] if multi else []) + [_num(r["k_n"], "{:g}"), _num(r["N"], "{:g}"),
             f"{r['mass_flow_rate']:.4g}", f"{r['v_mean']:.4g}", f"{100 * r['beta']:.1f}", _err(r, "mass_flow_rate"),
             _err(r, "v_mean"), _err(r, "beta"), _num(r["run_seconds"], "{:.1f}"), _num(r["compile_seconds"], "{:.1f}"),
             _num(ref["run_seconds"] / r["run_seconds"] if r["run_seconds"] else np.nan, "{:.3g}")]
            for _, r in order.iterrows()]
    paper_runs = _paper_model(runs)
    softest = paper_runs.iloc[-1] if len(paper_runs) else ref
    paper = [([""] if multi else []) + ["the paper, softest k<sub>n</sub>", "15", "&ndash;", "&ndash;",
              f"{100 * PAPER_SOFT['beta_exit_softest']:.0f} (softest)",
              f"&asymp; +{100 * PAPER_SOFT['mass_flow_rate']:.0f} (nearly double)",
              f"+{100 * PAPER_SOFT['v_mean']:.0f}", f"+{100 * PAPER_SOFT['beta']:.0f}", "&ndash;", "&ndash;", "&ndash;"]]
    head = (["model"] if multi else []) + [
        "k<sub>n</sub> (N/m)", "N", "m-dot (kg/s)", "&lang;v&rang; (m/s)", "&beta; (%)", "m-dot error (%)",
        "&lang;v&rang; error (%)", "&beta; error (%)", "run time (s)", "compile (s)", "reference time / run time"]
    replicas = int(ref.get("replicas", 1) or 1)
    pooled = (f" Each setting's {replicas} replicas (each its own bed) are pooled; the interval in brackets is 90 % "
              "from the replicas (their within-run errors, widened where the beds scatter beyond them)."
              if replicas > 1 else "")
    return (soft_findings(table, drain)
            + f"<p>The smooth channel at &alpha; = {ref['angle']:g} deg ({int(ref['free_particles'])} beads): the "
            f"reference k<sub>n</sub> = {ref['k_n']:g} N/m, N = {ref['N']:g} (the paper's: 10<sup>5</sup> N/m, N = 50), "
            f"then N = 15 at decreasing k<sub>n</sub>; each friction model against its own reference. Errors are "
            "100 (|q| / |q<sub>ref</sub>| - 1), positive when the run's magnitude is larger; &plusmn; one standard "
            f"error from both sides' Flyvbjerg-Petersen errors.{pooled} "
            f"The softest run of the paper's model (k<sub>n</sub> = {softest['k_n']:g} N/m) costs "
            f"{softest['run_seconds']:.1f} s against the reference's {ref['run_seconds']:.1f} s; its m-dot is off by "
            f"{softest['mass_flow_rate_error']:+.1f} %, &lang;v&rang; by {softest['v_mean_error']:+.1f} %, &beta; by "
            f"{softest['beta_error']:+.1f} % (the paper: m-dot nearly double, &beta; +38 %, &lang;v&rang; +27 %, and "
            "&beta; = 60 % at the exit).</p>"
            + _table(head, rows + paper, left=0) + resolution_table(table) + resolved_section(resolved)
            + critical_height_table(table, drain) + _bed_status(table))


def _bed_status(table: pd.DataFrame) -> str:
    moving = table[table["settled_at_rest"].astype(str).str.lower() == "false"]
    if not len(moving):
        return ""
    return (f"<p class=note>The channel's bed was not quite at rest when the slit opened (fastest bead "
            f"{moving['settled_max_speed'].max():.3g} m/s; the make target accepts it with --allow-moving-bed).</p>")


def scaled_section(stats: dict, table: pd.DataFrame | None) -> str:
    """Fig. 11's numbers from the measured errors of the softest run of the paper's model: the scale factor and the
    scaled centreline beta at each height, the paper's 43 % at the midpoint scaled by them (with the range their
    intervals give), and, labelled as the paper's, the same with its own 38 % / 27 %."""
    from granval.comparison.soft import free_fall_scale, scaled_curtain
    if table is None or not len(_runs_of(table)):
        return "<p class=note>No Fig. 11 here: it needs the soft-particle study's errors.</p>"
    runs = _paper_model(_runs_of(table))
    worst = (runs if len(runs) else _runs_of(table)).sort_values("k_n").iloc[0]
    e_beta, e_v = worst["beta_error"] / 100.0, worst["v_mean_error"] / 100.0
    sc = scaled_curtain(stats, e_beta, e_v)
    slit = stats["setting"]["slit_y"]
    rows = [[f"{(h['y'] - slit) * MM:.2f}", f"{h['factor']:.3f}", _num(100 * h["beta_centre"], "{:.1f}"),
             _num(100 * h["scaled_centre"], "{:.1f}")] for h in sc["heights"]]
    drop, v0, mid = -PAPER["midpoint_y"], sc["v0"], PAPER["beta_midpoint"]
    measured = 100 * mid * float(free_fall_scale(drop, v0, e_beta, e_v))
    bounds = []
    for end in ("hi", "lo"):        # larger errors, smaller factor: the interval's ends give the range
        if f"beta_error_{end}" in worst and np.isfinite(worst[f"beta_error_{end}"]):
            bounds.append(100 * mid * float(free_fall_scale(drop, v0, worst[f"beta_error_{end}"] / 100.0,
                                                            worst[f"v_mean_error_{end}"] / 100.0)))
    span = f" ({bounds[0]:.1f} to {bounds[1]:.1f} % over the errors' 90 % intervals)" if len(bounds) == 2 else ""
    papers = 100 * mid * float(free_fall_scale(drop, v0, PAPER_SOFT["beta"], PAPER_SOFT["v_mean"]))
    experiment, err = 100 * EXPERIMENT["beta"], 100 * EXPERIMENT["beta_err"]
    ref = table[table["reference"]].iloc[0]
    caveat = ("" if ref["k_n"] >= 1e5 and ref["N"] >= 50 else
              f" (this preset's reference, k<sub>n</sub> = {ref['k_n']:g} N/m, N = {ref['N']:g}, is not the paper's: "
              "the quick and paper presets' ladders measure it)")
    share = (100 * mid - measured) / (100 * mid - experiment)
    reaches = min(bounds or [measured]) <= experiment + err
    verdict = ("reaches the experiment's band: the measured softening can account for the gap, as the paper says"
               if reaches else f"stays above the experiment's {experiment:.0f} &plusmn; {err:.0f} %: the measured "
               f"softening accounts for {100 * share:.0f} % of the gap between the paper's 43 % and the experiment, "
               "so the measurements do not support the paper's conclusion that the beads' softness explains it")
    return (f"<p>The paper assumes the curtain's beads carry the channel's softest-case errors at the exit and then "
            "fall freely: each column keeps its flux &beta; v, so below the exit &beta;<sub>c</sub>/&beta; = "
            "[1/((1+e<sub>&beta;</sub>)(1+e<sub>v</sub>))] (v<sub>0</sub>&sup2; + 2gh)<sup>1/2</sup> / "
            "(v<sub>0</sub>&sup2;/(1+e<sub>v</sub>)&sup2; + 2gh)<sup>1/2</sup>, h the drop below the exit row. "
            f"<b>With the measured errors</b> of the softest run of the paper's model (k<sub>n</sub> = {worst['k_n']:g} "
            f"N/m, N = {worst['N']:g}): e<sub>&beta;</sub> = {100 * e_beta:+.1f} %, e<sub>v</sub> = {100 * e_v:+.1f} %, "
            f"v<sub>0</sub> = {v0:.3g} m/s at the curtain's top row, the paper's 43 % at y = -38.1 mm becomes "
            f"<b>{measured:.1f} %</b>{span}, which {verdict}{caveat}. With the paper's own errors (38 % and 27 %, the paper's, "
            f"not measured here) it becomes {papers:.1f} %, near the experiment's 21 &plusmn; 2 %.</p>"
            + _table(["y (mm)", "scale factor", "centreline &beta; (%)", "scaled centreline &beta; (%)"], rows, left=0))


def write_curtain_report(out: Path, *, preset: str, stats: dict, figures: list, kn_study: list | None = None,
                         soft: pd.DataFrame | None = None, drain: dict | None = None,
                         resolved: pd.DataFrame | None = None, curtain_drain: dict | None = None) -> Path:
    """The report; `drain`: RUN.drain.json of the draining hopper at Fig. 10's alpha (its critical height beside
    the ladder's bed; "not measured" without it), `resolved`: the softening study's resolved-n.csv,
    `curtain_drain`: RUN.drain.json of the curtain's hopper drained (scenes/curtain_drain.toml), its H_c beside
    the curtain's bed."""
    figures = [Path(f) for f in figures]
    st, flow = stats["setting"], stats["flow"]
    rate = "the paper's 30 frames/s" if abs(st["frame_rate"] - 30.0) < 1e-6 else \
        f"every stored frame ({st['frame_rate']:.4g} frames/s: the run is too short for 30 fps pairs)"
    parts = [
        "<!DOCTYPE html><html lang=en><head><meta charset=utf-8>",
        f"<title>Section 4: the particle curtain ({_esc(preset)})</title><style>{STYLE}</style></head><body>",
        "<h1>Section 4: the particle curtain</h1>",
        f"<p class=sub>Goetsch &amp; Regele (2015), the curtain of Wagner et al. (2012), preset <b>{_esc(preset)}</b>; "
        f"granval {_esc(__version__)}; generated {datetime.date.today().isoformat()}.<br>"
        f"{provenance([(None, stats)])}.</p>",
        soft_findings(soft, drain),   # where Fig. 10's measurements disagree with the paper: the first lines
        "<h2>The paper's statements and this run's numbers</h2>",
        _table(["quantity", "the paper (DEM, k<sub>n</sub> = 32 N/m, N = 15)", "the experiment (Wagner et al. 2012)",
                f"this run ({_esc(preset)})"], claims(stats), left=4),
        findings(stats),
        _heights_note(stats),
        "<p class=note>Definitions: beta is the volume of the spheres whose centres lie in a 2 D x 10 D bin over "
        "the bin's volume, averaged over frames (Section 4.1); the centreline beta is beta(x) interpolated at the "
        "centre line. <b>Width</b>, in all three columns: the curtain's extent from edge to edge, here the full width "
        "of beta(x) at 1/10 of its peak (crossings interpolated between bin centres). Neither source defines its "
        "width: the paper's &asymp; 4 mm is read off its Fig. 6 (where the profile at -38.1 mm ends), the "
        "experiment's 2 mm is the curtain's observed width in Wagner et al. (2012) as the paper quotes it; both are "
        "edge-to-edge widths, not half-maximum ones (a Gaussian's FWHM is 0.55 of its width at 1/10). The FWHM is "
        "given beside it and in the rows' table. The shape factor is FWHM / (2.355 &sigma;), &sigma; the second "
        "moment of beta(x): 1 for a Gaussian, 1.47 for a uniform profile. Velocities: displacements between frames, "
        f"{_esc(rate)}, from t = {st['t_start']:g} s; {st['n_blocks']} blocks for the errors. The mass flow rate is "
        f"the net mass passing down through the slit plane y = {st['slit_y']:g} m ({flow['crossings']} passages in "
        f"{flow['duration']:.3g} s).</p>",
        _scene_pictures(figures),
        "<h2>Preset and scale</h2>",
        f"<p>Preset <b>{_esc(preset)}</b> against the paper's run (Sections 4.1-4.2). " + _scale_note(stats) + "</p>",
        scale_table(stats),
        "<h2>The bed and the critical height</h2>", bed_section(stats, curtain_drain),
        "<h2>Cost</h2>", cost(stats),
        "<h2>Volume fraction (Fig. 6)</h2>", *[_figure(f, CAPTIONS["curtain-fig6"]) for f in figures
                                              if f.stem.startswith("curtain-fig6")],
        "<h2>Width and centreline volume fraction against y</h2>",
        *[_figure(f, CAPTIONS["curtain-width"]) for f in figures if f.stem.startswith("curtain-width")],
        row_table(stats),
        "<h2>Mean and fluctuation velocities (Figs. 7 and 8)</h2>",
        *[_figure(f, CAPTIONS[key]) for key in ("curtain-fig7", "curtain-fig8") for f in figures
          if f.stem.startswith(key)],
        "<h2>Stiffness and the curtain's width (Fig. 9)</h2>", kn_section(kn_study or []),
        *[_figure(f, CAPTIONS["curtain-fig9"]) for f in figures if f.stem.startswith("curtain-fig9")],
        "<h2>Soft-particle errors and what accuracy costs (Fig. 10)</h2>", soft_section(soft, drain, resolved),
        *[_figure(f, CAPTIONS["curtain-fig10"]) for f in figures if f.stem.startswith("curtain-fig10")],
        "<h2>The volume fraction scaled by the errors (Fig. 11)</h2>", scaled_section(stats, soft),
        *[_figure(f, CAPTIONS["curtain-fig11"]) for f in figures if f.stem.startswith("curtain-fig11")],
        "</body></html>",
    ]
    return write_page(out, parts)
