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
from granval.comparison.equivalence import FAMILY_ALPHA, VERDICTS
from granval.integrity import written_whole
from granval.reports.appendix_a import CASES, LABELS, PAPER_FINDINGS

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
.undecided { color: #7a5b00; font-weight: bold; }
.verdict { font-size: 1.1em; padding: 0.6em 0.9em; background: #f6f8fa; border-left: 4px solid #888; }
figure { margin: 1em 0 1.6em; break-inside: avoid; } figure img { width: 100%; }
figcaption { font-size: 0.88em; color: #444; }
.scene { break-inside: avoid; } .scene figure img { width: 58%; }
ul { padding-left: 1.3em; } li { margin: 0.2em 0; } .note { font-size: 0.88em; color: #555; }
@page { size: A4; margin: 12mm; }
@media print { body { max-width: none; margin: 0; padding: 0; font-size: 12px; } h2 { break-after: avoid; }
               table { break-inside: avoid; } }
"""

QUANTITY_NAMES = {"u_mean": "&lang;u&rang;", "v_mean": "&lang;v&rang;", "u_std": "u&prime;", "v_std": "v&prime;",
                  "beta": "&beta;"}

CAPTIONS = {
    "fig13": "Smooth-walled channel: the friction-model matrix, each case the mean of its independent replicas (the "
             "paper's Fig. 13). Blue: transverse u, red: streamwise v; (a) means, (b) fluctuations; error bars are "
             "the pooled standard errors (Flyvbjerg-Petersen blocks within runs, scatter between replicas).",
    "fig14": "Rough-walled channel (alpha = 54.2 deg), as Fig. 13 (the paper's Fig. 14).",
    "fig12-friction": "Friction sweep on the rough channel at alpha = 49.4 deg (the paper's Fig. 12), Numba with the "
                      "static model; darker shades are larger mu.",
    "fig12-restitution": "Restitution sweep, same set-up; darker shades are larger e.",
    "verdicts": "Each pair's difference and its 90 % interval in units of its margin (grey band: inside the margin); "
                "green equivalent, red different, grey inconclusive. Arrows: the interval runs beyond the axis.",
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
    for picture in [f for f in figures if f.stem.startswith("scene-")]:     # in the order given (the cases')
        case = picture.stem.removeprefix("scene-")
        parts += [f"<div class=scene><h3>{_esc(case)}</h3>",
                  _figure(picture, f"{case}: the last frame of the Numba static run, side view (x-y) and top view "
                                   "(x-z) to scale; beads coloured by speed, fixed beads grey; plane walls, hopper "
                                   "plates, slit, drag zone (Eq. 18) and statistics window outlined."), "</div>"]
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
    for (case, replica, tag), s in stats:
        if replica == 1:
            by_case.setdefault(case, {})[tag] = s
    rows = []
    for case in ("channel_smooth", "channel_rough"):
        runs = by_case.get(case, {})
        for tag in LABELS:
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


VERDICT_CLASS = {"equivalent": "agree", "different": "differ", "inconclusive": "undecided"}
QUANTITY_HTML = {"mass_flow_rate": "m&#775;", "v_mean": "&lang;v&rang;", "u_mean": "&lang;u&rang;",
                 "v_fluct": "v&prime;", "u_fluct": "u&prime;", "beta": "&beta;"}
KIND_TITLES = {"model": "Two friction models (the paper's question)", "same-law": "One law, two codes",
               "variant": "The paper's laws against LIGGGHTS' laws (Numba)", "sweep": "Fig. 12 sweeps against the base",
               "replica": "Independent replicas of one case"}


def _verdict(v: str) -> str:
    return f"<span class={VERDICT_CLASS.get(v, 'undecided')}>{_esc(v)}</span>"


def _interval(r) -> str:
    where = "" if not np.isfinite(r.x_over_W) else f" at x/W = {r.x_over_W:+.2f}"
    return (f"{r.difference:+.3g} [{r.ci_low:+.3g}, {r.ci_high:+.3g}]{where}")


def _verdict_rows(rows: pd.DataFrame) -> str:
    body = []
    for r in rows.itertuples():
        body.append([_esc(r.case), _esc(r.pair), QUANTITY_HTML.get(r.quantity, _esc(r.quantity)), _interval(r),
                     _num(r.margin), _verdict(r.verdict),
                     "" if r.verdict != "inconclusive" else _num(r.more_data, "{:.1f}&times;"),
                     f"{r.replicas_a}+{r.replicas_b}", _num(r.dof, "{:.0f}"), _num(100 * r.plateau, "{:.0f} %")])
    return _table(["case", "pair (a vs b)", "quantity", "a &minus; b [90 % interval] (deciding bin)", "margin",
                   "verdict", "more data needed", "replicas", "dof", "FP plateau"], body, left=3)


def _agreement(table: pd.DataFrame) -> str:
    """Every verdict, grouped by the kind of question (replica pairs summarised by their false-alarm count)."""
    out = []
    for kind in ("model", "same-law", "variant", "sweep"):
        rows = table[table["kind"] == kind]
        if len(rows):
            out.append(f"<h3>{_esc(KIND_TITLES[kind])}</h3>" + _verdict_rows(rows))
    return "".join(out)


def _false_alarms(table: pd.DataFrame) -> str:
    rows = table[table["kind"] == "replica"]
    if rows.empty:
        return "<p class=note>No case has two replicas here: the false-alarm rate was not measured.</p>"
    counts = rows["verdict"].value_counts()
    wrong = int(counts.get("different", 0))
    out = (f"<p>Sensitivity and false alarms: {len(rows)} replica-pair rows (two independent replicas of one "
           f"case, so no real difference): {int(counts.get('equivalent', 0))} equivalent, "
           f"{int(counts.get('inconclusive', 0))} inconclusive, <b>{wrong} different</b> "
           f"({100 * wrong / len(rows):.1f} %; the verdict rules allow at most 10 %, the familywise error of a "
           "`different` call).")
    by_case = [(case, int((group["verdict"] == "different").sum()), len(group))
               for case, group in rows.groupby("case", sort=False)]
    out += " By case: " + ", ".join(f"{_esc(case)} {k} of {n} ({100 * k / n:.0f} %)" for case, k, n in by_case) + "."
    over = [case for case, k, n in by_case if k > FAMILY_ALPHA * n]
    if over:
        out += (f" <b>Beyond the bound: {_esc(', '.join(over))}.</b> There, independent beds differ by more than one "
                "run's blocks can see (a bed-to-bed variation the within-run noise misses), so an interval from "
                "within-run noise is too narrow: a pair of such cases is judged on the scatter between its replicas "
                "only where the replicas visibly disagree, and with two replicas that check has little power. Read "
                "those cases' <i>equivalent</i> and <i>different</i> as provisional until more replicas are run.")
    return out + "</p>"


def _answer(table: pd.DataFrame) -> str:
    """The first section: the paper's claim, and what the measured differences say about it."""
    out = ["<p>The paper (Appendix A): <i>&ldquo;In general, both models produce roughly equivalent results, however "
           "the full linear model requires additional computational expense and memory.&rdquo;</i> Here that claim is "
           "an equivalence test per quantity: the static model (Eq. 16) against the full linear model (Eqs. 12-15), "
           "both with the paper's laws in the Numba engine, each case run as independent replicas.</p>"]
    model = table[(table["kind"] == "model") & (table["pair"] == "numba-static vs numba-history")]
    for case, rows in model.groupby("case", sort=False):
        by = {v: [QUANTITY_HTML.get(q, q) for q in rows.loc[rows["verdict"] == v, "quantity"]] for v in VERDICTS}
        parts = [f"{_verdict(v)} on {', '.join(by[v])}" for v in VERDICTS if by[v]]
        out.append(f"<p class=verdict><b>{_esc(CASES.get(case, case))}</b>: static vs history is "
                   + "; ".join(parts) + ".</p>")
        out.append(_verdict_rows(rows))
    sens = table[(table["kind"] == "sweep") & (table["pair"] == "mu0 vs base") & (table["quantity"] == "v_mean")]
    for r in sens.itertuples():
        out.append(f"<p>Can the test see a difference? mu = 0 against mu = 0.092 on &lang;v&rang; (the paper: mu has "
                   f"&ldquo;the most pronounced effect on &lang;v&rang;&rdquo;): {_interval(r)} m/s against a margin "
                   f"of {r.margin:.3g} m/s: {_verdict(r.verdict)}.</p>")
    out.append(_false_alarms(table))
    return "".join(out)


def _margins() -> str:
    from granval.comparison.equivalence import MARGINS
    rows = [[QUANTITY_HTML[q], f"{100 * m.fraction:g} % of the reference's "
             + ("plug speed" if m.scale == "plug_speed" else "value (per bin)"), _esc(m.source)]
            for q, m in MARGINS.items()]
    return ("<p>The margins were fixed before any run was judged by them, in one place "
            "(comparison/equivalence.py); the reference is the second case of a pair.</p>"
            + _table(["quantity", "margin", "source"], rows, left=3))


def _regime(stats) -> str:
    """Is each case's window the paper's channel flow (comparison/regime.py), from the pooled replicas."""
    from granval.comparison.agreement import pooled_profile
    from granval.comparison.regime import channel_regime, is_channel_flow
    groups: dict[tuple, list] = {}
    for (case, replica, tag), s in stats:
        groups.setdefault((case, tag), []).append(s)
    rows = []
    for (case, tag), runs in groups.items():
        if tag not in ("numba-static", "numba-history") or "estimates" not in runs[0]:
            continue
        reg = channel_regime(pooled_profile(runs), runs[0]["statistics"]["y_window"], runs[0]["info"].get("hopper_top"))
        cell = {k: f"{'&#10003;' if ok else '&#10007;'} {value:.3g} ({'&lt;' if k in ('plug', 'flat') else '&gt;'} "
                   f"{limit:.3g})" for k, (value, limit, ok) in reg.items()}
        rows.append([_esc(case), _esc(LABELS.get(tag, tag)), cell.get("plug", ""), cell.get("flat", ""),
                     cell.get("dense", ""), cell.get("above", ""),
                     "<span class=agree>channel flow</span>" if is_channel_flow(reg)
                     else "<span class=differ>not the paper's channel flow</span>"])
    if not rows:
        return ""
    return ("<p>Before its numbers stand for the paper's channel, each window must show channel flow: a plug "
            "(max |&lang;u&rang;| / plug speed &lt; 0.1), flat (&lang;v&rang; within 5 % over |x/W| &lt; 0.3), dense "
            "(core &beta; &gt; 0.55), and above the hopper plates (window bottom &gt; plate top, m).</p>"
            + _table(["case", "run", "plug", "flat", "dense", "above the hopper", "verdict"], rows, left=2))


def _beds(stats) -> str:
    """Each replica's bed: how still it was when the slit opened (the paper starts from a static bed)."""
    rows, seen = [], set()
    for (case, replica, tag), s in stats:
        i = s["info"]
        if (case, replica) in seen or "settled_max_speed" not in i:
            continue
        seen.add((case, replica))
        rows.append([_esc(case), f"r{replica}", _num(i.get("settled_max_speed"), "{:.2e}"),
                     _esc("yes" if i.get("settled_at_rest") else "NO"),
                     _esc("allowed" if i.get("allow_moving_bed") else "")])
    if not rows:
        return ""
    return _table(["case", "replica", "fastest particle at opening (m/s)", "at rest", "moving bed"], rows, left=2)


def _runs(stats) -> str:
    rows = []
    for (case, replica, tag), s in stats:
        i, flow = s["info"], s.get("flow") or {}
        model = i.get("tangential", "")
        if i.get("liggghts_tangential"):
            model += f" ({i['liggghts_tangential']})"
        rows.append([_esc(case), _esc(f"r{replica} {tag}"), _esc(_engine(i)),
                     _esc(model), _num(i.get("friction")), _num(i.get("restitution")), _num(i.get("angle")),
                     _num(i.get("free_particles"), "{:d}"), _num(i.get("steps"), "{:d}"),
                     _num(i.get("run_seconds"), "{:.1f}"), _num(i.get("compile_seconds"), "{:.1f}"),
                     _num((i.get("particle_steps_per_s") or np.nan) / 1e6, "{:.2f}"),
                     f"{_num(flow.get('rate'), '{:.4g}')} &plusmn; {_num(flow.get('err'), '{:.2g}')}"])
    rest = sorted({(i.get("settle_rest_speed"), i.get("settle_cap")) for i in (s["info"] for _, s in stats)
                   if i.get("settle_rest_speed") is not None})
    criterion = "; ".join(f"below {v:g} m/s, settled for at most {cap:g} s" for v, cap in rest)
    moving = [f"{case} r{replica} {tag}" for (case, replica, tag), s in stats
              if s["info"].get("settled_at_rest") is False]
    notes = (f"<p class=note>Run (s): the warm time stepping alone; compile (s): the JIT compile or cache load of "
             f"the kernels and the set-up before it (0 for LIGGGHTS, compiled ahead of time). Bed: the fastest "
             f"free particle of the settled bed when the slit opened (at rest: {_esc(criterion or 'no [settle]')}"
             f").</p>")
    if moving:
        notes += (f"<p class=differ>Started from a bed NOT at rest (allowed by --allow-moving-bed): "
                  f"{_esc(', '.join(moving))}. Their statistics carry the settling transient.</p>")
    return _table(["case", "run", "engine", "tangential", "&mu;", "e", "&alpha; (deg)", "free particles", "steps",
                   "run (s)", "compile (s)", "M particle-steps/s", "m&#775; (kg/s)"],
                  rows, left=4) + notes


def _engine(info: dict) -> str:
    """'LIGGGHTS-PUBLIC 3.8.0' as LIGGGHTS names itself; our engine as 'granval <version>'."""
    if info.get("engine") == "liggghts":
        return str(info.get("engine_version", "LIGGGHTS"))
    return f"granval {info.get('engine_version', '')}"


def _scenes(stats) -> str:
    seen, rows = set(), []
    for (case, replica, tag), s in stats:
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
    for (case, replica, tag), s in stats:
        if replica == 1:
            by[(case, tag)] = s["info"].get("run_seconds", np.nan)   # warm: the JIT compile is not in it
    rows = []
    for case in ("channel_smooth", "channel_rough"):
        for engine in ("numba", "liggghts"):
            static, history = by.get((case, f"{engine}-static")), by.get((case, f"{engine}-history"))
            if static and history:
                rows.append([_esc(case), engine, _num(static, "{:.1f}"), _num(history, "{:.1f}"),
                             _num(history / static, "{:.2f}")])
    table = pd.read_csv(bench) if bench and Path(bench).exists() else None
    out = "" if table is None else _model_cost(table)
    if rows:
        out += ("<p>The same ratio from these runs' own times (same bed, same steps; warm run times, the JIT compile "
                "excluded, of single runs on a shared machine that may also have been stopped: see the provenance "
                "line; they bound each run's cost, they do not measure the model's):</p>"
                + _table(["case", "engine", "static run (s)", "history run (s)", "history / static"], rows, left=2))
    if table is not None:
        out += f"<h3>Benchmark ({_esc(Path(bench).name)})</h3>" + _bench(table)
    else:
        out += ('<p class=note>No benchmark CSV given (e.g. reports/build/bench.csv with columns scene, engine, '
                "workers, particles, steps, wall_s, particle_steps_per_s): only the runs' own times are shown.</p>")
    return out


BENCH_COLUMNS = {"scene", "engine", "workers", "particles", "particle_steps_per_s"}


def _bench_rates(table: pd.DataFrame) -> dict:
    """(scene, engine, workers) -> M particle-steps/s of a granval bench CSV's throughput rows (not its profile
    or start-up rows)."""
    rate = table[table["engine"].isin(["numba", "liggghts"]) & ~table["scene"].str.contains(":")
                 & ~table["scene"].str.startswith("compile")]
    return {(r.scene, r.engine, int(r.workers)): r.particle_steps_per_s / 1e6 for r in rate.itertuples()}


def _model_cost(table: pd.DataFrame) -> str:
    """What the full linear model costs against the static one, from the idle bench: the ratio of their times per
    particle-step, one core each, on the bed at rest and on the discharging channel."""
    if not BENCH_COLUMNS <= set(table.columns):
        return ""
    rate = {(scene, engine): r for (scene, engine, workers), r in _bench_rates(table).items() if workers == 1}
    parts = []
    for engine, name in (("numba", "Numba"), ("liggghts", "LIGGGHTS")):
        ratios = [f"{rate[(f'{where}-static', engine)] / rate[(f'{where}-history', engine)]:.2f} ({label})"
                  for where, label in (("bed", "bed at rest"), ("channel", "discharging channel"))
                  if (f"{where}-static", engine) in rate and (f"{where}-history", engine) in rate]
        if ratios:
            parts.append(f"{name} {', '.join(ratios)}")
    if not parts:
        return ""
    return ("<p>The full linear model carries a spring per contact. On an idle machine (the benchmark below, one "
            "core) it takes this many times the static model's time per particle-step: " + "; ".join(parts) + ".</p>")


def _bench(table: pd.DataFrame) -> str:
    """A bench CSV (granval bench) as a reader wants it: per scene the rates of both engines on 1 and 2 workers in
    M particle-steps/s, the ratios that matter (Numba over LIGGGHTS on one core, Numba's 2 threads over 1), the
    start-up rows beneath; a CSV without the rates or their engines is shown as it is."""
    if not BENCH_COLUMNS <= set(table.columns):
        cols = [c for c in table.columns if c != "note"]
        return _table(cols, [[_esc(r[c]) if isinstance(r[c], str) else _num(r[c]) for c in cols]
                             for _, r in table.iterrows()], left=2)
    by = _bench_rates(table)
    particles = dict(zip(table["scene"], table["particles"]))
    rows = []
    for scene in dict.fromkeys(scene for scene, _, _ in by):
        n1, n2 = by.get((scene, "numba", 1)), by.get((scene, "numba", 2))
        l1, l2 = by.get((scene, "liggghts", 1)), by.get((scene, "liggghts", 2))
        rows.append([_esc(scene), f"{int(particles[scene]):,}", _num(n1, "{:.2f}"), _num(n2, "{:.2f}"), _num(l1, "{:.2f}"),
                     _num(l2, "{:.2f}"), _num(n1 / l1 if n1 and l1 else None, "{:.2f}"),
                     _num(n2 / n1 if n1 and n2 else None, "{:.2f}")])
    out = ("<p>M particle-steps per second on an idle machine (medians of repeated runs; LIGGGHTS: its own loop "
           "time).</p>" + _table(["scene", "particles", "Numba 1", "Numba 2", "LIGGGHTS 1", "LIGGGHTS 2",
                                   "Numba 1 / LIGGGHTS 1", "Numba 2 / Numba 1"], rows, left=1))
    start = table[table["scene"].str.startswith("compile")]
    if len(start):
        out += "<p>" + "; ".join(f"{_esc(r.scene)}: {r.wall_s:.1f} s" for r in start.itertuples()) + \
               " (a scene's kernels compiled, or loaded from the cache, before its first step).</p>"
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


def provenance(stats) -> str:
    """Commit, machine, engines and the total run time: what a published report must state."""
    import platform
    import subprocess
    try:
        commit = subprocess.run(["git", "rev-parse", "--short=12", "HEAD"], capture_output=True, text=True,
                                cwd=Path(__file__).parent, timeout=10).stdout.strip() or "unknown"
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], capture_output=True,
                               text=True, cwd=Path(__file__).parent, timeout=10).stdout.strip()
        commit += " (with uncommitted changes)" if dirty else ""
    except (OSError, subprocess.SubprocessError):
        commit = "unknown"
    engines = sorted({_engine(s["info"]) for _, s in stats})
    total = sum(float(s["info"].get("run_seconds") or s["info"].get("wall_s") or 0.0) for _, s in stats)
    compiling = sum(float(s["info"].get("compile_seconds") or 0.0) for _, s in stats)
    cpus = os.cpu_count()
    return (f"commit {_esc(commit)}; machine {_esc(platform.node())} ({_esc(platform.machine())}, {cpus} cores, "
            f"{_esc(platform.python_implementation())} {_esc(platform.python_version())}); engines "
            f"{_esc(', '.join(engines))}; {len(stats)} runs, {total / 3600:.2f} h of run time in all (warm time "
            f"stepping; {compiling / 3600:.2f} h more of JIT compile and set-up). Each run time is the wall clock "
            "of its stepping: it includes any time the run shared the cores (make -j2 runs two at a time, beside "
            "other work) or was stopped, so it bounds the run's cost from above; the engines' rates on an idle "
            "machine are the benchmark's")


def write_report(out: Path, *, preset: str, stats: list, figures: list, agreement: pd.DataFrame,
                 bench: str | None = None, experiment: str | None = None, accuracy: str | None = None,
                 verification: str | None = None) -> Path:
    from granval.reports.verification import section as verification_section
    figures = [Path(f) for f in figures]
    pick = {k: [f for f in figures if f.stem.startswith(k)] for k in ("fig13", "fig14", "fig12", "fig2-", "verdicts-")}
    experiment_note = (f"Experimental points: {_esc(Path(experiment).name)} (Natarajan et al. 1995, digitized)."
                       if experiment else "No digitized experimental CSV was given (--experiment / EXPERIMENT=): "
                       "the figures show the simulations only.")
    cases = "".join(f"<li><b>{_esc(k)}</b>: {_esc(v)}</li>" for k, v in CASES.items())
    replicas = sorted({replica for (_, replica, _), _ in stats})
    parts = [
        "<!DOCTYPE html><html lang=en><head><meta charset=utf-8>",
        f"<title>Appendix A: friction model and parameters ({_esc(preset)})</title><style>{STYLE}</style></head><body>",
        "<h1>Appendix A: effect of collision model and parameters</h1>",
        f"<p class=sub>Goetsch &amp; Regele (2015) channel flow, preset <b>{_esc(preset)}</b>, {len(replicas)} "
        f"independent replica(s) per case; granval {_esc(__version__)}; generated "
        f"{datetime.date.today().isoformat()}.<br>{provenance(stats)}.</p>",
        "<h2>Does the static friction model change channel-flow statistics?</h2>", _answer(agreement),
        "<h2>Is this the paper's flow?</h2>", _regime(stats), _scene_pictures(figures),
        "<h2>Verdicts</h2>",
        "<p>Each row: the difference a &minus; b of one quantity, its 90 % confidence interval (t-distribution with "
        "the degrees of freedom available), the margin, and the verdict: <b>equivalent</b> (the interval lies inside "
        "&plusmn;margin), <b>different</b> (it excludes 0 and reaches beyond the margin; for profiles at the "
        "Bonferroni level over the bins), <b>inconclusive</b> (neither; the factor says about how much more replicas "
        "or flow time would decide). Profiles are judged bin by bin; the row shows the deciding bin.</p>",
        _agreement(agreement), _false_alarms(agreement), *[_figure(f) for f in pick["verdicts-"]],
        "<h3>Margins</h3>", _margins(),
        "<h2>Friction model (Figs. 13 and 14)</h2>", *[_figure(f) for f in pick["fig13"] + pick["fig14"]],
        "<h3>The same quantities per run (replica 1)</h3>", _model_comparison(stats),
        "<h2>Parameter sweeps (Fig. 12)</h2>", *[_figure(f) for f in pick["fig12"]],
        *(["<h2>Hopper angle (Fig. 2, Eq. 19)</h2>"] + [_figure(f) for f in pick["fig2-"]] if pick["fig2-"] else []),
        f"<p class=note>{experiment_note}</p>",
        "<h2>What the paper reports</h2><ul>" + "".join(f"<li>{_esc(t)}</li>" for t in PAPER_FINDINGS) + "</ul>",
        "<h2>Accuracy and cost</h2>", _accuracy(accuracy), _cost(stats, bench),
        "<h2>Noise</h2>",
        "<p>Every case is run as independent replicas: each replica's bed is settled from its own random packing "
        "(the [sample] seed + K &minus; 1), with the slit closed (Section 2.4), and every model and engine of that "
        "replica starts from that bed. Within a run, the error of each time average comes from Flyvbjerg-Petersen "
        "blocking (block lengths doubled until the Lee-Needs-Towler criterion finds the plateau; the share of "
        "errors that reached it is the 'FP plateau' column). Across replicas, the scatter of the replica means "
        "replaces the within-run errors where it is larger than they allow (chi-square test at 10 %).</p>",
        _beds(stats),
        verification_section(verification),
        "<h2>Runs</h2>", _runs(stats),
        "<h2>Scenes</h2><ul>" + cases + "</ul>", _scenes(stats),
        "</body></html>",
    ]
    return write_page(out, parts)


def write_page(out: Path, parts: list[str]) -> Path:
    """The report's parts joined into one HTML file, written to a partial name and renamed: complete or absent."""
    out.parent.mkdir(parents=True, exist_ok=True)
    with written_whole(out) as partial:
        partial.write_text("\n".join(parts))
    return out
