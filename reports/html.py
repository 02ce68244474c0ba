"""The Appendix A report as one self-contained HTML file: figures embedded as base64 PNG, no external resources,
print styles for the PDF (Chromium prints this same file).
"""
from __future__ import annotations

import base64
import datetime
import html
import os
from pathlib import Path

import numpy as np
import pandas as pd

from granval import __version__
from granval.reports.appendix_a import CASES, LABELS, PAIRS, PAPER_FINDINGS

STYLE = """
body { font: 15px/1.45 "DejaVu Sans", "Helvetica Neue", Arial, sans-serif; color: #222; max-width: 1060px;
       margin: 2em auto; padding: 0 1.5em; }
h1 { font-size: 1.6em; margin-bottom: 0.1em; } h2 { font-size: 1.25em; border-bottom: 1px solid #ccc;
     padding-bottom: 0.2em; margin-top: 1.8em; } h3 { font-size: 1.05em; margin-bottom: 0.3em; }
.sub { color: #666; margin-top: 0; }
table { border-collapse: collapse; margin: 0.6em 0 1em; font-size: 0.84em; }
th, td { border-bottom: 1px solid #ddd; padding: 0.25em 0.6em; text-align: right; vertical-align: top; }
th { background: #f3f3f3; } td { white-space: nowrap; } td.l, th.l { text-align: left; white-space: normal; }
.agree { color: #1a7f37; font-weight: bold; } .differ { color: #b42318; font-weight: bold; }
.verdict { font-size: 1.1em; padding: 0.6em 0.9em; background: #f6f8fa; border-left: 4px solid #888; }
figure { margin: 1em 0 1.6em; break-inside: avoid; } figure img { width: 100%; }
figcaption { font-size: 0.88em; color: #444; }
ul { padding-left: 1.3em; } li { margin: 0.2em 0; } .note { font-size: 0.88em; color: #555; }
@page { size: A4; margin: 12mm; }
@media print { body { max-width: none; margin: 0; padding: 0; font-size: 12px; } h2 { break-after: avoid; }
               table { break-inside: avoid; } }
"""

QUANTITY_NAMES = {"u_mean": "&lang;u&rang;", "v_mean": "&lang;v&rang;", "u_std": "u&prime;", "v_std": "v&prime;",
                  "beta": "&beta;"}

CAPTIONS = {
    "fig13": "Smooth-walled channel: the four friction-model runs from one settled bed (the paper's Fig. 13). "
             "Blue: transverse u, red: streamwise v; (a) means, (b) fluctuations; error bars are block-averaging "
             "standard errors.",
    "fig14": "Rough-walled channel (alpha = 54.2 deg), as Fig. 13 (the paper's Fig. 14).",
    "fig12-friction": "Friction sweep on the rough channel at alpha = 49.4 deg (the paper's Fig. 12), Numba with the "
                      "static model; darker shades are larger mu.",
    "fig12-restitution": "Restitution sweep, same set-up; darker shades are larger e.",
    "z": "Per-bin z of each compared pair; the grey band is the pair's RMS-z limit.",
    "fig2": "Mass flow rate against the hopper angle (the paper's Fig. 2), Eq. 19 fitted to the two largest angles.",
    "accuracy": "Accuracy against cost (the paper's Fig. 10 with the cost axis it lacks): relative error of e, the "
                "mass flow rate, <v> and beta below the slit against one core's time for the run; the dashed line "
                "is the reference's own flow-rate uncertainty (differences below it are noise).",
}


def _esc(value) -> str:
    return html.escape(str(value))


def _num(value, fmt="{:.3g}") -> str:
    if value is None or (isinstance(value, float) and not np.isfinite(value)):
        return "&ndash;"
    return fmt.format(value) if isinstance(value, (int, float, np.floating, np.integer)) else _esc(value)


def _table(header: list[str], rows: list[list[str]], left: int = 1) -> str:
    """HTML table; the first `left` columns left-aligned (text), the rest right-aligned (numbers)."""
    def cells(row, tag):
        return "".join(f"<{tag}{' class=l' if k < left else ''}>{c}</{tag}>" for k, c in enumerate(row))
    body = "".join(f"<tr>{cells(r, 'td')}</tr>" for r in rows)
    return f"<table><tr>{cells(header, 'th')}</tr>{body}</table>"


def _figure(path: str | Path, caption: str | None = None) -> str:
    path = Path(path)
    data = base64.b64encode(path.read_bytes()).decode()
    key = next((k for k in CAPTIONS if path.stem.startswith(k)), "")
    return (f'<figure><img alt="{_esc(path.stem)}" src="data:image/png;base64,{data}">'
            f"<figcaption>{_esc(caption or CAPTIONS.get(key, path.stem))}</figcaption></figure>")


def _scene_pictures(figures: list[Path]) -> str:
    """Each case's scene (granval snapshot: figures/scene-<case>.png) and its strip of frames (frames-<case>.png)."""
    parts = []
    for picture in sorted(f for f in figures if f.stem.startswith("scene-")):
        case = picture.stem.removeprefix("scene-")
        parts += [f"<h3>{_esc(case)}</h3>",
                  _figure(picture, f"{case}: the last frame of the Numba static run, side view (x-y) and top view "
                                   "(x-z) to scale; beads coloured by speed, fixed beads grey; plane walls, hopper "
                                   "plates, slit, drag zone (Eq. 18) and statistics window outlined.")]
        strip = picture.with_name(f"frames-{case}.png")
        if strip in figures:
            parts.append(_figure(strip, f"{case}: side views of frames spread over the run (the bed opening, "
                                        "the curtain below the slit, recycling through the drag zone)."))
    return "<h2>The scenes</h2>" + "".join(parts) if parts else ""


def _wall_value(profile: pd.DataFrame, column: str) -> float:
    """Mean of a statistic over the outermost populated bin on each side (the value 'at the wall')."""
    rows = profile[np.isfinite(profile[column])]
    if rows.empty:
        return np.nan
    return float(np.mean([rows[column].iloc[0], rows[column].iloc[-1]]))


def _model_comparison(stats) -> str:
    """Numbers behind the paper's friction-model statements: static against the full (history) model."""
    from granval.comparison.runstats import profile_of
    by_case: dict[str, dict] = {}
    for (case, tag), s in stats:
        by_case.setdefault(case, {})[tag] = s
    rows = []
    for case in ("channel_smooth", "channel_rough"):
        runs = by_case.get(case, {})
        for tag in ("numba-static", "numba-history", "liggghts-history", "liggghts-static"):
            if tag not in runs:
                continue
            p = profile_of(runs[tag])
            flow = runs[tag].get("flow") or {}
            rows.append([_esc(case), _esc(LABELS[tag]), _num(float(np.nanmean(p["v_mean"]))),
                         _num(_wall_value(p, "v_mean")), _num(float(np.nanmean(p["v_std"]))),
                         _num(float(np.nanmean(p["u_std"]))), _num(flow.get("rate"), "{:.4g}")])
    if not rows:
        return ""
    return _table(["case", "run", "&lang;v&rang; mean over bins (m/s)", "&lang;v&rang; at the walls (m/s)",
                   "v&prime; mean (m/s)", "u&prime; mean (m/s)", "m&#775; (kg/s)"], rows, left=2)


def _agreement(table: pd.DataFrame) -> str:
    rows = []
    for _, r in table.iterrows():
        z = " ".join(f"{QUANTITY_NAMES[q]}&nbsp;{r[f'z_rms_{q}']:.2f}" for q in QUANTITY_NAMES)
        ok = str(r["verdict"]).startswith("agree")
        rows.append([_esc(r["case"]), _esc(r["question"]), z,
                     f"{r['flow_ratio']:.3f} &plusmn; {r['flow_ratio_err']:.3f}",
                     f"{r['limit_means']:g} / {r['limit_flow']:g}",
                     f"<span class={'agree' if ok else 'differ'}>{_esc(r['verdict'])}</span>"])
    return _table(["case", "pair (a vs b)", "RMS z per quantity", "m&#775; ratio a/b", "limits (RMS z / flow z)",
                   "verdict"], rows, left=3)


def _runs(stats) -> str:
    rows = []
    for (case, tag), s in stats:
        i, flow = s["info"], s.get("flow") or {}
        model = i.get("tangential", "")
        if i.get("liggghts_tangential"):
            model += f" ({i['liggghts_tangential']})"
        rows.append([_esc(case), _esc(tag), _esc(_engine(i)),
                     _esc(model), _num(i.get("friction")), _num(i.get("restitution")), _num(i.get("angle")),
                     _num(i.get("free_particles"), "{:d}"), _num(i.get("steps"), "{:d}"),
                     _num(i.get("wall_s"), "{:.1f}"), _num((i.get("particle_steps_per_s") or np.nan) / 1e6, "{:.2f}"),
                     f"{_num(flow.get('rate'), '{:.4g}')} &plusmn; {_num(flow.get('err'), '{:.2g}')}"])
    return _table(["case", "run", "engine", "tangential", "&mu;", "e", "&alpha; (deg)", "free particles", "steps",
                   "wall (s)", "M particle-steps/s", "m&#775; (kg/s)"], rows, left=4)


def _engine(info: dict) -> str:
    """'LIGGGHTS-PUBLIC 3.8.0' as LIGGGHTS names itself; our engine as 'granval <version>'."""
    if info.get("engine") == "liggghts":
        return str(info.get("engine_version", "LIGGGHTS"))
    return f"granval {info.get('engine_version', '')}"


def _scenes(stats) -> str:
    seen, rows = set(), []
    for (case, tag), s in stats:
        if case in seen:
            continue
        seen.add(case)
        i, st = s["info"], s["statistics"]
        rows.append([_esc(case), _esc(i.get("scene_path", "")), _num(i.get("free_particles"), "{:d}"),
                     _num(i.get("normal_stiffness")), _num(i.get("angle")), _num(i.get("duration")),
                     _num(i.get("dt"), "{:.3g}"),
                     _esc(f"{st['y_window'][0]:g}-{st['y_window'][1]:g}" if st["y_window"] else "box"),
                     _num(st["start"]), _num(st["n_blocks"], "{:d}"),
                     _esc(Path(i.get("overrides", {}).get("settled", "")).name)])
    return _table(["case", "scene", "free particles", "k_n (N/m)", "&alpha; (deg)", "flow time (s)", "dt (s)",
                   "y window (m)", "averaging from (s)", "blocks", "settled bed"], rows, left=2)


def _cost(stats, bench: str | None) -> str:
    """Accuracy against cost: the history model's wall time relative to static, and a bench CSV if one is given."""
    by: dict[tuple, float] = {}
    for (case, tag), s in stats:
        by[(case, tag)] = s["info"].get("wall_s", np.nan)
    rows = []
    for case in ("channel_smooth", "channel_rough"):
        for engine in ("numba", "liggghts"):
            static, history = by.get((case, f"{engine}-static")), by.get((case, f"{engine}-history"))
            if static and history:
                rows.append([_esc(case), engine, _num(static, "{:.1f}"), _num(history, "{:.1f}"),
                             _num(history / static, "{:.2f}")])
    out = ""
    if rows:
        out += ("<p>The full linear model carries a spring per contact; its cost against the static model in these "
                "runs (same bed, same steps; wall times of single runs on a shared machine, so read the ratios as rough):</p>"
                + _table(["case", "engine", "static wall (s)", "history wall (s)", "history / static"], rows, left=2))
    if bench and Path(bench).exists():
        table = pd.read_csv(bench)
        cols = [c for c in ("scene", "engine", "workers", "particles", "steps", "wall_s", "particle_steps_per_s")
                if c in table]
        body = [[_esc(r[c]) if c in ("scene", "engine") else _num(r[c]) for c in cols] for _, r in table.iterrows()]
        out += f"<h3>Benchmark ({_esc(Path(bench).name)})</h3>" + _table(cols, body, left=2)
    else:
        out += ('<p class=note>No benchmark CSV given (e.g. reports/build/bench.csv with columns scene, engine, '
                "workers, particles, steps, wall_s, particle_steps_per_s): only the runs' own times are shown.</p>")
    return out


def _accuracy(accuracy: str | None) -> str:
    """The accuracy-vs-cost study (granval accuracy): its figure and the N = 15 against N = 50 answer."""
    if not accuracy or not Path(accuracy).exists():
        return ('<p class=note>No accuracy study given (make accuracy writes reports/build/accuracy.csv and '
                ".png).</p>")
    table = pd.read_csv(accuracy)
    out = ""
    png = Path(accuracy).with_suffix(".png")
    if png.exists():
        out += _figure(png)
    rows = []
    for (integrator, tangential), group in table.groupby(["integrator", "tangential"], sort=False):
        ref_k = table["k_n"].max()
        fast = group[(group["N"] == 15) & (group["k_n"] == ref_k)]
        slow = group[(group["N"] == 50) & (group["k_n"] == ref_k)]
        if len(fast) and len(slow):
            a, b = fast.iloc[0], slow.iloc[0]
            cost = "cpu_s" if "cpu_s" in table else "wall_s"
            rows.append([_esc(integrator), _esc(tangential), _num(b[cost] / a[cost], "{:.2f}"),
                         _num(100 * a["e_error"], "{:.2f}"), _num(100 * b["e_error"], "{:.2f}"),
                         _num(100 * a["flow_error"], "{:.1f}"), _num(100 * b["flow_error"], "{:.1f}"),
                         _num(100 * a["v_exit_error"], "{:.1f}"), _num(100 * a["beta_exit_error"], "{:.1f}")])
    if rows:
        noise = 100 * table["reference_flow_uncertainty"].astype(float)
        out += (f"<p>How much faster is N = 15 than N = 50, and what does it cost? (errors in %, against each "
                f"friction model's resolved run; their own flow-rate uncertainty is {noise.min():.1f}-"
                f"{noise.max():.1f} %)</p>"
                + _table(["integrator", "friction", "N=50 / N=15 time", "e error N=15", "e error N=50",
                          "flow error N=15", "flow error N=50", "&lt;v&gt; exit N=15", "&beta; exit N=15"],
                         rows, left=2))
    return out


def write_report(out: Path, *, preset: str, stats: list, figures: list, agreement: pd.DataFrame,
                 bench: str | None = None, experiment: str | None = None, accuracy: str | None = None) -> Path:
    figures = [Path(f) for f in figures]
    agreed = sum(str(v).startswith("agree") for v in agreement["verdict"])
    verdict = (f"{agreed} of {len(agreement)} compared pairs agree within their thresholds."
               if len(agreement) else "No pairs to compare.")
    pick = {k: [f for f in figures if f.stem.startswith(k)] for k in ("fig13", "fig14", "fig12", "fig2-", "z-")}
    thresholds = "".join(
        f"<li>{_esc(p.question)}: RMS z &lt; {p.thresholds.mean_z_rms:g} (means), "
        f"{p.thresholds.fluctuation_z_rms:g} (fluctuations), {p.thresholds.beta_z_rms:g} (&beta;); "
        f"|m&#775; ratio &minus; 1| / error &lt; {p.thresholds.flow_ratio_z:g}</li>" for p in PAIRS)
    experiment_note = (f"Experimental points: {_esc(Path(experiment).name)} (Natarajan et al. 1995, digitized)."
                       if experiment else "No digitized experimental CSV was given (--experiment / EXPERIMENT=): "
                       "the figures show the simulations only.")
    cases = "".join(f"<li><b>{_esc(k)}</b>: {_esc(v)}</li>" for k, v in CASES.items())
    parts = [
        "<!DOCTYPE html><html lang=en><head><meta charset=utf-8>",
        f"<title>Appendix A: friction model and parameters ({_esc(preset)})</title><style>{STYLE}</style></head><body>",
        "<h1>Appendix A: effect of collision model and parameters</h1>",
        f"<p class=sub>Goetsch &amp; Regele (2015) channel flow, preset <b>{_esc(preset)}</b>; granval "
        f"{_esc(__version__)}; generated {datetime.date.today().isoformat()}.</p>",
        f"<p class=verdict>{verdict}</p>",
        _scene_pictures(figures),
        "<h2>What the paper reports</h2><ul>" + "".join(f"<li>{_esc(t)}</li>" for t in PAPER_FINDINGS) + "</ul>",
        "<h3>The same quantities in these runs</h3>", _model_comparison(stats),
        "<h2>Agreement</h2>",
        "<p>Per bin, z = (a &minus; b) / &radic;(e<sub>a</sub>&sup2; + e<sub>b</sub>&sup2;) with block-averaging "
        "errors; per quantity the RMS of z over the bins both runs populated; the mass flow rates through the slit "
        "as a ratio with its propagated error.</p>", _agreement(agreement),
        "<p class=note>Limits per pair:</p><ul class=note>" + thresholds + "</ul>",
        "<h2>Friction model (Figs. 13 and 14)</h2>", *[_figure(f) for f in pick["fig13"] + pick["fig14"]],
        *[_figure(f) for f in pick["z-"]],
        "<h2>Parameter sweeps (Fig. 12)</h2>", *[_figure(f) for f in pick["fig12"]],
        *(["<h2>Hopper angle (Fig. 2, Eq. 19)</h2>"] + [_figure(f) for f in pick["fig2-"]] if pick["fig2-"] else []),
        f"<p class=note>{experiment_note}</p>",
        "<h2>Accuracy and cost</h2>", _accuracy(accuracy), _cost(stats, bench),
        "<h2>Runs</h2>", _runs(stats),
        "<h2>Scenes</h2><ul>" + cases + "</ul>", _scenes(stats),
        "<p class=note>Every case starts from one bed settled by the Numba engine with the slit closed "
        "(Section 2.4); the models and engines differ only after the slit opens. A small preset (ci) averages a "
        "fraction of a second of flow: its statistics are noisy, and its verdicts say whether the codes agree, "
        "not how the paper's full-size flow behaves.</p>",
        "</body></html>",
    ]
    out.parent.mkdir(parents=True, exist_ok=True)
    partial = out.with_name(out.name + ".partial")
    partial.write_text("\n".join(parts))
    os.replace(partial, out)
    return out
