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
from granval.comparison.equivalence import FAMILY_ALPHA
from granval.integrity import written_whole
from granval.matrix import LAWS, parse_tag
from granval.reports.appendix_a import CASES, LABELS, MODEL_CASES, PAPER_FINDINGS
from granval.schema import SceneError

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
    "fig13": "Smooth-walled channel (the paper's Fig. 13): its two series, the paper's code with the static model "
             "(Numba) and LIGGGHTS with the full linear model, each the mean of its independent replicas. Blue: "
             "transverse u, red: streamwise v, in mm/s; (a) means, (b) fluctuations; error bars are the pooled "
             "standard errors (Flyvbjerg-Petersen blocks within runs, scatter between replicas). Every other engine "
             "and law: the appendix figure.",
    "fig14": "Rough-walled channel (alpha = 54.2 deg), as Fig. 13 (the paper's Fig. 14).",
    "fig13-channel_smooth-all": "Smooth-walled channel, every engine and law of the matrix, as Fig. 13.",
    "fig14-channel_rough-all": "Rough-walled channel, every engine and law of the matrix, as Fig. 14.",
    "fig12-friction": "Friction sweep on the rough channel at alpha = 49.4 deg (the paper's Fig. 12), Numba with the "
                      "static model; darker shades are larger mu.",
    "fig12-restitution": "Restitution sweep, same set-up; darker shades are larger e.",
    "verdicts": "Each pair's difference and the interval that decided its verdict, in units of its margin (grey "
                "band: inside the margin); green equivalent, red different, grey inconclusive. Arrows: the "
                "interval runs beyond the axis; its difference and interval, in margins, are written right of it.",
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
    key = max((k for k in CAPTIONS if path.stem.startswith(k)), key=len, default="")   # the most specific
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
    for case in MODEL_CASES:
        runs = by_case.get(case, {})
        for tag in LABELS:
            if tag not in runs:
                continue
            p = profile_of(runs[tag])
            flow = runs[tag].get("flow") or {}
            mm = "{:.2f}"
            rows.append([_esc(case), _esc(LABELS[tag]), _num(1e3 * float(np.nanmean(p["v_mean"])), mm),
                         _num(1e3 * _wall_value(p, "v_mean"), mm), _num(1e3 * float(np.nanmean(p["v_std"])), mm),
                         _num(1e3 * float(np.nanmean(p["u_std"])), mm),
                         _num(1e3 * flow["rate"] if flow.get("rate") is not None else None, "{:.2f}")])
    if not rows:
        return ""
    return _table(["case", "run", "&lang;v&rang; mean over bins (mm/s)", "&lang;v&rang; at the walls (mm/s)",
                   "v&prime; mean (mm/s)", "u&prime; mean (mm/s)", "m&#775; (g/s)"], rows, left=2)


VERDICT_CLASS = {"equivalent": "agree", "different": "differ", "inconclusive": "undecided", "supported": "agree",
                 "contradicted": "differ"}
QUANTITY_HTML = {"mass_flow_rate": "m&#775;", "v_mean": "&lang;v&rang;", "u_mean": "&lang;u&rang;",
                 "v_fluct": "v&prime;", "u_fluct": "u&prime;", "beta": "&beta;"}
KIND_TITLES = {"model": "Two friction models (the paper's question)", "same-law": "One law, two codes",
               "reference": "Two references, one claimed model (LIGGGHTS against LAMMPS)",
               "variant": "The paper's laws against LIGGGHTS' laws (Numba)", "sweep": "Fig. 12 sweeps against the base",
               "replica": "Independent replicas of one case"}
# the report's units: velocities in mm/s, beta in % (of the volume), m-dot in g/s
UNITS = {"mass_flow_rate": (1e3, "g/s"), "v_mean": (1e3, "mm/s"), "u_mean": (1e3, "mm/s"), "v_fluct": (1e3, "mm/s"),
         "u_fluct": (1e3, "mm/s"), "beta": (1e2, "%")}
# the short words of the run matrix's tag grammar (granval/matrix.py's parse_tag): engines, law variants, models
SHORT_WORDS = {"numba": "N", "liggghts": "L", "lammps": "LM", "history": "full"}


def _tag_of(text: str):
    """`text` read as a run matrix tag, or None where it is none."""
    try:
        return parse_tag(text)
    except SceneError:
        return None


def short_tag(text: str) -> str:
    """A tag's short name, word by word: N static (L law) mu0.05; a text that is no tag as it is."""
    if _tag_of(text) is None:
        return text
    engine, tangential, *rest = text.split("-")
    words = [SHORT_WORDS.get(engine, engine), SHORT_WORDS.get(tangential, tangential)]
    return " ".join(words + [f"({SHORT_WORDS.get(LAWS[w], LAWS[w])} law)" if w in LAWS else w for w in rest])


def short_pair(name: str) -> str:
    """A pair's short name: N = Numba, L = LIGGGHTS, static = Eq. 16, full = the history model (Eqs. 12-15)."""
    parts = name.split(" vs ")
    if len(parts) != 2:
        return name
    a, b = parts
    if b == "base" or " r" in a:
        tag, _, rep = a.partition(" ")
        return f"{short_tag(tag)} {rep} vs {b}".replace("  ", " ") if rep else name
    return f"{short_tag(a)} vs {short_tag(b)}"


def regime_checked(tag: str) -> bool:
    """Whether the regime table shows a tag's runs: Numba's (the paper's code) with the paper's laws and the
    scene's own parameters (a tag of no words past its model)."""
    t = _tag_of(tag)
    return t is not None and t.engine == "numba" and not t.options


def _unit(quantity: str):
    key = next((q for q in UNITS if str(quantity).startswith(q)), None)
    return UNITS.get(key, (1.0, ""))


def _in_units(quantity: str, value, fmt="{:+.2f}") -> str:
    factor, unit = _unit(quantity)
    return _num(value * factor if value is not None and np.isfinite(value) else None, fmt) + (f" {unit}" if unit else "")


def _verdict(v: str) -> str:
    return f"<span class={VERDICT_CLASS.get(v, 'undecided')}>{_esc(v)}</span>"


def _interval(r) -> str:
    """The deciding difference and interval in the report's units, with its level and bin."""
    factor, unit = _unit(r.quantity)
    where = "" if not np.isfinite(r.x_over_W) else f" at x/W = {r.x_over_W:+.2f}"
    level = getattr(r, "level", np.nan)
    level = "" if not np.isfinite(level) or abs(level - 0.9) < 1e-9 else f" ({100 * level:.1f} %)"
    return (f"{factor * r.difference:+.2f} [{factor * r.ci_low:+.2f}, {factor * r.ci_high:+.2f}] {unit}{level}"
            f"{where}")


def _yes(value) -> bool:
    return str(value).lower() == "true"


def _verdict_rows(rows: pd.DataFrame, provisional: set = frozenset()) -> str:
    body = []
    for r in rows.itertuples():
        flag = " <i>provisional</i>" if r.case in provisional else ""
        body.append([_esc(r.case), _esc(short_pair(r.pair)), QUANTITY_HTML.get(r.quantity, _esc(r.quantity)),
                     _interval(r), _in_units(r.quantity, r.margin, "{:.2f}"), _verdict(r.verdict) + flag,
                     "yes" if _yes(getattr(r, "nonzero", False)) else "no",
                     "" if _yes(getattr(r, "resolvable", True)) else "not resolvable",
                     "" if r.verdict != "inconclusive" else _num(r.more_data, "{:.1f}&times;"),
                     f"{r.replicas_a}+{r.replicas_b}", _num(r.dof, "{:.0f}"), _num(100 * r.plateau, "{:.0f} %")])
    return _table(["case", "pair (a vs b)", "quantity", "a &minus; b [deciding interval] (bin)", "margin",
                   "verdict", "nonzero", "resolvable", "more data needed", "replicas", "dof", "FP plateau"],
                  body, left=3)


def _agreement(table: pd.DataFrame, provisional: set = frozenset()) -> str:
    """Every verdict, grouped by the kind of question (replica pairs summarised by the calibration)."""
    out = []
    for kind in ("model", "same-law", "reference", "variant", "sweep"):
        rows = table[table["kind"] == kind]
        if len(rows):
            out.append(f"<h3>{_esc(KIND_TITLES[kind])}</h3>" + _verdict_rows(rows, provisional))
    return "".join(out)


def _false_alarms(table: pd.DataFrame) -> str:
    """The calibration (comparison/calibration.py) per case: the replica pairs' false-alarm rate with its
    Clopper-Pearson interval and the coverage of zero, and the cases whose verdicts are provisional."""
    from granval.comparison.calibration import calibration, overall
    rows = table[table["kind"] == "replica"]
    if rows.empty:
        return "<p class=note>No case has two replicas here: the false-alarm rate was not measured.</p>"
    counts = rows["verdict"].value_counts()
    total = overall(table)
    out = (f"<p>Calibration: {len(rows)} replica-pair rows (two independent replicas of one case, so no real "
           f"difference), judged with the pooled estimator the verdicts use: {int(counts.get('equivalent', 0))} "
           f"equivalent, {int(counts.get('inconclusive', 0))} inconclusive, <b>{total['different']} different</b> "
           f"({100 * total['rate']:.1f} %, 90 % interval {100 * total['rate_low']:.1f}-{100 * total['rate_high']:.1f} "
           f"%; the verdict rules allow at most {100 * FAMILY_ALPHA:g} %).</p>")
    cal = calibration(table)
    body = [[_esc(r.case), f"{r.different} of {r.rows} ({100 * r.rate:.0f} %)",
             f"{100 * r.rate_low:.0f}-{100 * r.rate_high:.0f} %", f"{r.nonzero} of {r.rows}",
             _num(100 * r.coverage, "{:.1f} %"), f"{100 * r.coverage_low:.1f}-{100 * r.coverage_high:.1f} %",
             "<span class=agree>met</span>" if r.met else "<span class=differ>not met: provisional</span>"]
            for r in cal.itertuples()]
    out += _table(["case", "different", "90 % interval", "nonzero", "zero covered (90 % intervals)",
                   "90 % interval", "calibration"], body, left=1)
    over = [r.case for r in cal.itertuples() if not r.met]
    if over:
        out += (f"<p><b>Beyond the bound: {_esc(', '.join(over))}.</b> There, independent beds differ by more than "
                "the estimator allows for (a bed-to-bed variation its intervals miss), so its intervals are too "
                "narrow: read those cases' <i>equivalent</i> and <i>different</i> as provisional (marked so in "
                "every table) until more replicas or paired beds are run.</p>")
    return out


def _claims(claims: pd.DataFrame | None) -> str:
    """The first table: Appendix A's statements, each with its rule, the measured value and interval, verdict."""
    if claims is None or claims.empty:
        return "<p class=note>No claims table given (granval claims writes claims.csv).</p>"
    body, seen = [], set()
    for r in claims.itertuples():
        q = str(r.quantity)
        first = (r.claim, r.rule) not in seen      # the statement and its rule once, on the claim's first row
        seen.add((r.claim, r.rule))
        if q.startswith(("time", "memory")):
            measured = _num(r.measured, "{:.2f}&times;")
        elif q.startswith("all"):
            measured = _num(100 * r.measured if np.isfinite(r.measured) else None, "{:.0f} % equivalent")
        else:
            factor, unit = _unit(q)
            measured = (f"{_num(factor * r.measured, '{:+.2f}')} [{_num(factor * r.ci_low, '{:+.2f}')}, "
                        f"{_num(factor * r.ci_high, '{:+.2f}')}] {unit}")
        body.append([_esc(r.claim) if first else "", _esc(r.statement) if first else "", _esc(short_pair(r.pair)),
                     _esc(q), _esc(r.rule) if first else "", measured,
                     _verdict(r.verdict), "<b>provisional</b>" if _yes(r.provisional) else ""])
    return _table(["", "statement", "pair", "quantity", "rule (fixed before the runs)", "measured [interval]",
                   "verdict", ""], body, left=5)


def _claims_answer(claims: pd.DataFrame | None) -> str:
    """One sentence: how many claims are supported, contradicted, undecided, and provisional."""
    if claims is None or claims.empty:
        return ""
    n = claims["verdict"].value_counts()
    prov = int(claims["provisional"].map(_yes).sum())
    return (f"<p class=verdict>Of {len(claims)} claim tests: {int(n.get('supported', 0))} supported, "
            f"{int(n.get('contradicted', 0))} contradicted, {int(n.get('inconclusive', 0))} inconclusive"
            f"{f'; {prov} provisional (their case fails the calibration)' if prov else ''}.</p>")


def _answer(table: pd.DataFrame) -> str:
    """The paper's claim, and the sensitivity check that shows the test can see a difference."""
    out = ["<p>The paper (Appendix A): <i>&ldquo;In general, both models produce roughly equivalent results, however "
           "the full linear model requires additional computational expense and memory.&rdquo;</i> Each statement "
           "of its Appendix A is a test above (rules in docs/appendix-a-verdicts.md), judged on the paper's own pair "
           "(Numba with the static model against LIGGGHTS with the full linear model) and on the within-engine "
           "pairs. N = Numba, L = LIGGGHTS, LM = LAMMPS, static = Eq. 16, full = Eqs. 12-15.</p>"]
    sens = table[(table["kind"] == "sweep") & (table["pair"] == "mu0 vs base") & (table["quantity"] == "v_mean")]
    for r in sens.itertuples():
        out.append(f"<p>Can the test see a difference? mu = 0 against mu = 0.092 on &lang;v&rang; (the paper: mu has "
                   f"&ldquo;the most pronounced effect on &lang;v&rang;&rdquo;): {_interval(r)} against a margin "
                   f"of {_in_units(r.quantity, r.margin, '{:.2f}')}: {_verdict(r.verdict)}.</p>")
    return "".join(out)


PAPER_PARAMETERS = {
    "k_n (N/m)": "1e5 (Table 1)",
    "N (steps per collision)": "&ge; 50 (Section 2.3)",
    "integrator": "RK2 (Section 2.3)",
    "free beads": "not stated for the channel",
    "bed height": "H = 0.75 m; m&#775; constant above 0.2 m (Section 3.2)",
    "statistics window (m)": "not stated; the experiment's bins 2 cm high",
    "averaging time (s)": "not stated",
    "replicas per case": "1",
}


def _parameters(stats, effect: dict[str, str] | None = None) -> str:
    """The paper's parameters beside the runs' (each distinct value of the runs listed), and each departure's
    measured effect where the softening ladder measures it (`effect`: parameter -> cell)."""
    effect = effect or {}
    def values(get):
        found = sorted({v for v in (get(s) for _, s in stats) if v is not None}, key=str)
        return ", ".join(str(v) for v in found) if found else "&ndash;"
    replicas = sorted({replica for (_, replica, _), _ in stats})
    run = {
        "k_n (N/m)": values(lambda s: f"{s['info'].get('normal_stiffness'):g}"
                            if s["info"].get("normal_stiffness") is not None else None),
        "N (steps per collision)": values(lambda s: f"{s['info'].get('steps_per_collision'):g}"
                                          if s["info"].get("steps_per_collision") is not None else None),
        "integrator": values(lambda s: s["info"].get("integrator")),
        "free beads": values(lambda s: s["info"].get("free_particles")),
        "bed height": values(lambda s: f"{s['info']['bed_height']:.3g} m" if s["info"].get("bed_height") else None),
        "statistics window (m)": values(lambda s: "-".join(f"{y:g}" for y in s["statistics"]["y_window"])
                                        if s["statistics"].get("y_window") else None),
        "averaging time (s)": values(lambda s: f"{s['info']['duration'] - s['statistics']['start']:.3g}"
                                     if s["info"].get("duration") is not None else None),
        "replicas per case": str(len(replicas)),
    }
    rows = [[k, PAPER_PARAMETERS[k], _esc(run[k]) if "&" not in run[k] else run[k], effect.get(k, DEPARTURE_UNMEASURED)]
            for k in PAPER_PARAMETERS]
    return _table(["parameter", "the paper", "these runs", "its measured effect"], rows, left=4)


# what the softening ladder measures (granval/matrix.toml [softening]): k_n, N and the integrator in the runs' own
# geometry; bead count, bed height, window and averaging time are not varied by it
DEPARTURE_UNMEASURED = "not measured (the softening ladder varies k_n, N and the integrator only)"
PRICED = ("k_n (N/m)", "N (steps per collision)")
MODEL_WORD = {"static": "static (Eq. 16)", "history": "full (Eqs. 12-15)"}
# the departures that other sections answer
BESIDE_THE_LADDER = {"bed height": "checked, not priced: the regime check below sets the surface beside H<sub>c</sub>, "
                                   "above which m&#775; does not depend on it (Section 3.2)",
                     "replicas per case": "no bias: they set the intervals' width (Margins)"}


def _departure_effects(softening: list[dict] | None, preset: str) -> dict[str, str]:
    """The parameters table's last column for k_n, N and the integrator: where the softening table has this preset's
    rows, a pointer to the price table below; else how to measure it."""
    if not softening:
        hint = ("not measured here (make softening PRESET=flow measures it for the presets granval/matrix.toml "
                "[softening] prices: runs/&lt;preset&gt;/softening-errors.csv)")
        return {**BESIDE_THE_LADDER, **{k: hint for k in (*PRICED, "integrator")}}
    from granval.comparison.soft import RESOLVED
    priced, rk2 = _priced_rows(softening, preset)
    return {**BESIDE_THE_LADDER, **{k: (f"the table below: errors against k_n = {_stiffness(RESOLVED[0])} N/m, "
                                        f"N = {RESOLVED[1]:g}" if priced else
                   f"not measured (no row of preset {_esc(preset)} in the softening table)") for k in PRICED},
            "integrator": ("the table below: RK2 at the preset's (k_n, N)" if rk2 else
                           "not measured (no RK2 row in the softening table)")}


def _stiffness(k_n: float) -> str:
    """k_n as the paper writes it: 1e5, not 100000."""
    return f"{k_n:.0e}".replace("e+0", "e")


def _priced_rows(softening: list[dict], preset: str) -> tuple[list[dict], list[dict]]:
    """The softening rows that price the preset: its own (k_n, N) (role "preset"), and RK2 where the ladder ran it."""
    return ([r for r in softening if r.get("preset") == preset and r.get("role") == "preset"],
            [r for r in softening if r.get("integrator") == "rk2"])


def _price(softening: list[dict] | None, preset: str) -> str:
    """The price of the preset's (k_n, N): per case and friction model, each Appendix A
    quantity's error against the resolved reference (k_n = 1e5 N/m, N = 50) in %, with its 90 % interval from the
    replicas, and the same for RK2 at the preset's (k_n, N) where the ladder ran it."""
    if not softening:
        return ""
    from granval.comparison.noise import QUANTITIES
    from granval.comparison.soft import LIMIT, RESOLVED, within_limit
    priced, rk2 = _priced_rows(softening, preset)
    chosen = priced + [r for r in rk2 if r not in priced]
    if not chosen:
        return ""
    groups: dict[tuple, dict] = {}
    for r in chosen:
        key = (r["case"], r["tangential"], r.get("integrator") or "verlet", r["normal_stiffness"], r["steps_per_collision"])
        groups.setdefault(key, {})[r["quantity"]] = r
    body = []
    for (case, tangential, integrator, k_n, n), by_q in sorted(groups.items(), key=lambda kv: tuple(map(str, kv[0]))):
        any_row = next(iter(by_q.values()))
        cells = [f"{_num(by_q[q]['error_percent'], '{:+.1f}')} [{_num(by_q[q]['ci_low'], '{:+.1f}')}, "
                 f"{_num(by_q[q]['ci_high'], '{:+.1f}')}]" if q in by_q else "&ndash;" for q in QUANTITIES]
        body.append([_esc(case), _esc(MODEL_WORD.get(tangential, tangential)), _esc(integrator),
                     f"{float(k_n):g} / {float(n):g}", f"{int(any_row['replicas'])} / {int(any_row['reference_replicas'])}",
                     *cells])
    within = sum(within_limit(r) for g in groups.values() for r in g.values())
    total = sum(len(g) for g in groups.values())
    return ("<p>The price of the departures in k_n, N and the integrator: each quantity's error (%, 90 % interval "
            f"from the replicas) against the same geometry at the paper's k_n = {_stiffness(RESOLVED[0])} N/m and "
            f"N = {RESOLVED[1]:g}, per friction model (granval softening-errors). {within} of {total} intervals lie "
            f"wholly within the paper's {LIMIT:g} %.</p>"
            + _table(["case", "model", "integrator", "k_n / N", "replicas (run / reference)",
                      *[QUANTITY_HTML[q] for q in QUANTITIES]], body, left=3))


def _margins(table: pd.DataFrame, stats) -> str:
    """Per case and quantity: the margin beside the typical 90 % half-width, and whether it is resolvable."""
    from granval.comparison.margins import resolution
    from granval.reports.pipeline import sweep_margins
    by_case: dict[str, dict[str, list]] = {}
    for (case, replica, tag), s in stats:
        by_case.setdefault(case, {}).setdefault(tag, []).append(s)
    margins, sweep_case = sweep_margins(by_case)
    rule = [[QUANTITY_HTML[q], f"{100 * m.fraction:.3g} &plusmn; {100 * m.se:.2g} % of the reference's "
             + ("plug speed" if m.scale == "plug_speed" else "value (per bin)"), _esc(m.source)]
            for q, m in margins.items()]
    res = resolution(table)
    body = [[_esc(r.case), QUANTITY_HTML.get(r.quantity, _esc(r.quantity)), _in_units(r.quantity, r.margin, "{:.3g}"),
             _in_units(r.quantity, r.half_width, "{:.3g}"), _num(r.sweep_reach, "{:.1f}"),
             "yes" if r.resolvable else f"<b>no</b>: {_esc(r.why)}"] for r in res.itertuples()]
    origin = ("from the sensitivity sweep of " + _esc(sweep_case)) if sweep_case else \
        "<b>the fallback</b> (no sensitivity sweep among these runs)"
    return (f"<p>The margin of each quantity is the change the measured uncertainty of mu and e makes in it (ASME "
            f"V&amp;V 20), {origin}, as a fraction of each pair's reference; the rule is docs/appendix-a-verdicts.md's, "
            "fixed before the runs.</p>" + _table(["quantity", "margin", "source"], rule, left=3)
            + "<p>Can this budget resolve it? The margin beside the typical half-width of a 90 % interval (median "
            "over the pairs and bins), and the largest difference the sweep makes, in margins: a quantity whose "
            "half-width is not below its margin, or that no plausible input change moves beyond it, is named "
            "and its verdicts are not counted for a claim.</p>"
            + _table(["case", "quantity", "margin", "typical half-width", "largest sweep difference (margins)",
                      "resolvable"], body, left=2))


def _regime(stats) -> str:
    """Is each case's window the paper's channel flow (comparison/regime.py), from the pooled replicas."""
    from granval.comparison.agreement import pooled_profile
    from granval.comparison.regime import channel_regime, is_channel_flow
    from granval.reports.appendix_a import BED_HEIGHT_DEFINITION, bed_line, bed_top, critical_height
    groups: dict[tuple, list] = {}
    for (case, replica, tag), s in stats:
        groups.setdefault((case, tag), []).append(s)
    rows, lines = [], []
    for (case, tag), runs in groups.items():
        if not regime_checked(tag) or "estimates" not in runs[0]:
            continue
        critical, source = critical_height(stats, case)
        reg = channel_regime(pooled_profile(runs), runs[0]["statistics"]["y_window"], runs[0]["info"].get("hopper_top"))
        top = bed_top(runs, critical)
        reg.update(top["regime"] if top["arrival"] is not None else {})
        below = ("plug", "flat", "landing")       # criteria met below their limit; the others above it
        cell = {k: (f"{'&#10003;' if ok else '&#10007;'} {value:.3g} ({'&lt;' if k in below else '&gt;'} "
                    f"{limit:.3g})" if ok is not None else "not measured")
                for k, (value, limit, ok) in reg.items()}
        rows.append([_esc(case), _esc(LABELS.get(tag, tag)), cell.get("plug", ""), cell.get("flat", ""),
                     cell.get("dense", ""), cell.get("above", ""), cell.get("landing", ""), cell.get("above H_c", ""),
                     "<span class=agree>channel flow</span>" if is_channel_flow(reg)
                     else "<span class=differ>not the paper's channel flow</span>"
                     if any(ok is False for _, _, ok in reg.values()) else "not established (a criterion not measured)"])
        lines.append(f"<li>{_esc(bed_line(case, top, source))}</li>")
    if not rows:
        return ""
    return ("<p>Before its numbers stand for the paper's channel, each window must show channel flow: a plug "
            "(max |&lang;u&rang;| / plug speed &lt; 0.1), flat (&lang;v&rang; within 5 % over |x/W| &lt; 0.3), dense "
            "(core &beta; &gt; 0.55), above the hopper plates (window bottom &gt; plate top, m), beads landing at "
            "about the drag zone's terminal velocity (arrival speed / v<sub>t</sub> &lt; 1.5: the drag zone ends "
            "just above the bed, Section 2.5) and the bed's surface above the critical height H<sub>c</sub> that "
            "granval drain measures (its lowest frame, m above the slit, Section 3.2). " + BED_HEIGHT_DEFINITION
            + "</p>"
            + _table(["case", "run", "plug", "flat", "dense", "above the hopper", "landing (v / v_t)",
                      "surface above H_c", "verdict"], rows, left=2)
            + "<ul>" + "".join(lines) + "</ul>")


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
             f"the kernels and the set-up before it (0 for LIGGGHTS and LAMMPS, compiled ahead of time). Bed: the "
             f"fastest free particle of the settled bed when the slit opened (at rest: {_esc(criterion or 'no [settle]')}"
             f").</p>")
    if moving:
        notes += (f"<p class=differ>Started from a bed NOT at rest (allowed by --allow-moving-bed): "
                  f"{_esc(', '.join(moving))}. Their statistics carry the settling transient.</p>")
    return _table(["case", "run", "engine", "tangential", "&mu;", "e", "&alpha; (deg)", "free particles", "steps",
                   "run (s)", "compile (s)", "M particle-steps/s", "m&#775; (kg/s)"],
                  rows, left=4) + notes


def _engine(info: dict) -> str:
    """'LIGGGHTS-PUBLIC 3.8.0' as LIGGGHTS names itself, 'LAMMPS 22 Jul 2025 - Update 4'; our engine as
    'granval <version>'."""
    if info.get("engine") == "liggghts":
        return str(info.get("engine_version", "LIGGGHTS"))
    if info.get("engine") == "lammps":
        return f"LAMMPS {info.get('engine_version', '')}"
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
    for case in MODEL_CASES:
        for engine in ("numba", "liggghts", "lammps"):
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
    rate = table[table["engine"].isin(["numba", "liggghts", "lammps", "lammps-omp"]) & ~table["scene"].str.contains(":")
                 & ~table["scene"].str.startswith(("compile", "memory-"))]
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
    lammps = any(engine.startswith("lammps") for _, engine, _ in by)   # older bench files have no LAMMPS rows
    rows = []
    for scene in dict.fromkeys(scene for scene, _, _ in by):
        n1, n2 = by.get((scene, "numba", 1)), by.get((scene, "numba", 2))
        l1, l2 = by.get((scene, "liggghts", 1)), by.get((scene, "liggghts", 2))
        m1, m2 = by.get((scene, "lammps", 1)), by.get((scene, "lammps-omp", 2))
        peer = max((r for r in (l1, m1) if r), default=None)   # the faster peer on one core
        row = [_esc(scene), f"{int(particles[scene]):,}", _num(n1, "{:.2f}"), _num(n2, "{:.2f}"), _num(l1, "{:.2f}"),
               _num(l2, "{:.2f}")]
        row += [_num(m1, "{:.2f}"), _num(m2, "{:.2f}")] if lammps else []
        row += [_num(n1 / l1 if n1 and l1 else None, "{:.2f}")]
        row += [_num(n1 / peer if n1 and peer else None, "{:.2f}")] if lammps else []
        rows.append(row + [_num(n2 / n1 if n1 and n2 else None, "{:.2f}")])
    head = ["scene", "particles", "Numba 1", "Numba 2", "LIGGGHTS 1", "LIGGGHTS 2"]
    head += ["LAMMPS 1", "LAMMPS omp 2"] if lammps else []
    head += ["Numba 1 / LIGGGHTS 1"] + (["Numba 1 / faster peer 1"] if lammps else []) + ["Numba 2 / Numba 1"]
    peers = ("LIGGGHTS and LAMMPS: their own loop time; LAMMPS omp: one process of 2 OpenMP threads" if lammps
             else "LIGGGHTS: its own loop time")
    out = (f"<p>M particle-steps per second on an idle machine (medians of repeated runs; {peers}).</p>"
           + _table(head, rows, left=1))
    out += _bench_memory(table)
    start = table[table["scene"].str.startswith("compile")]
    if len(start):
        out += "<p>" + "; ".join(f"{_esc(r.scene)}: {r.wall_s:.1f} s" for r in start.itertuples()) + \
               " (a scene's kernels compiled, or loaded from the cache, before its first step).</p>"
    return out


def _bench_memory(table: pd.DataFrame) -> str:
    """The bench's memory per particle (its memory-static and memory-history rows): per engine both models' bytes
    per particle and their ratio, with the peaks they come from; nothing for a bench without them."""
    if "bytes_per_particle" not in table.columns:
        return ""
    memory = table[table["scene"].isin(["memory-static", "memory-history"])]
    rows = []
    for engine in dict.fromkeys(memory["engine"]):
        mine = memory[memory["engine"] == engine].set_index("scene")
        static, full = (float(mine["bytes_per_particle"].get(f"memory-{m}", np.nan)) for m in ("static", "history"))
        notes = "; ".join(f"{m}: {_esc(str(mine['note'].get(f'memory-{m}', '')))}" for m in ("static", "history")
                          if f"memory-{m}" in mine.index)
        name = {"numba": "Numba", "liggghts": "LIGGGHTS", "lammps": "LAMMPS"}.get(engine, engine)
        rows.append([_esc(name), _num(static, "{:.0f}"), _num(full, "{:.0f}"),
                     _num(full / static if static > 0 and full > 0 else None, "{:.2f}"), notes])
    if not rows:
        return ""
    return ("<p>Memory per particle: the growth of the peak resident memory of the engine's one process (the Numba "
            "engine's Python process, a peer's binary) from the lowest fifth of ten bench beds side by side to all "
            "ten, at rest in one box, per particle added, so that what the process holds at any count (executable, "
            "libraries, compiled kernels, the box's cells) drops out; one worker, 50 steps.</p>"
            + _table(["engine", "static (B/particle)", "full linear (B/particle)", "full / static", "peaks"], rows,
                     left=1))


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

    from granval.provenance import code_revision
    commit = code_revision(str(Path(__file__).parent)).replace("+changes", " (with uncommitted changes)")
    made = {}
    for _, s in stats:
        at = s["info"].get("code_commit") or "not recorded"
        made[at] = made.get(at, 0) + 1
    runs_at = ", ".join(f"{_esc(c)} ({n})" for c, n in sorted(made.items()))
    engines = sorted({_engine(s["info"]) for _, s in stats})
    total = sum(float(s["info"].get("run_seconds") or s["info"].get("wall_s") or 0.0) for _, s in stats)
    compiling = sum(float(s["info"].get("compile_seconds") or 0.0) for _, s in stats)
    cpus = os.cpu_count()
    return (f"commit {_esc(commit)} (the runs: {runs_at}); machine {_esc(platform.node())} ({_esc(platform.machine())}, {cpus} cores, "
            f"{_esc(platform.python_implementation())} {_esc(platform.python_version())}); engines "
            f"{_esc(', '.join(engines))}; {len(stats)} runs, {total / 3600:.2f} h of run time in all (warm time "
            f"stepping; {compiling / 3600:.2f} h more of JIT compile and set-up). Each run time is the wall clock "
            "of its stepping: it includes any time the run shared the cores (make -j2 runs two at a time, beside "
            "other work) or was stopped, so it bounds the run's cost from above; the engines' rates on an idle "
            "machine are the benchmark's")


def write_report(out: Path, *, preset: str, stats: list, figures: list, agreement: pd.DataFrame,
                 claims: pd.DataFrame | None = None, bench: str | None = None, experiment: str | None = None,
                 accuracy: str | None = None, verification: str | None = None,
                 softening: list[dict] | None = None) -> Path:
    from granval.comparison.calibration import failing_cases
    from granval.reports.verification import section as verification_section
    figures = [Path(f) for f in figures]
    pick = {k: [f for f in figures if f.stem.startswith(k) and not f.stem.endswith("-all")]
            for k in ("fig13", "fig14", "fig12", "fig2-", "verdicts-")}
    every_model = [f for f in figures if f.stem.startswith(("fig13", "fig14")) and f.stem.endswith("-all")]
    experiment_note = (f"Experimental points: {_esc(Path(experiment).name)} (Natarajan et al. 1995, digitized)."
                       if experiment else "No digitized experimental CSV was given (--experiment / EXPERIMENT=): "
                       "the figures show the simulations only.")
    cases = "".join(f"<li><b>{_esc(k)}</b>: {_esc(v)}</li>" for k, v in CASES.items())
    replicas = sorted({replica for (_, replica, _), _ in stats})
    provisional = failing_cases(agreement)
    parts = [
        "<!DOCTYPE html><html lang=en><head><meta charset=utf-8>",
        f"<title>Appendix A: friction model and parameters ({_esc(preset)})</title><style>{STYLE}</style></head><body>",
        "<h1>Appendix A: effect of collision model and parameters</h1>",
        f"<p class=sub>Goetsch &amp; Regele (2015) channel flow, preset <b>{_esc(preset)}</b>, {len(replicas)} "
        f"independent replica(s) per case; granval {_esc(__version__)}; generated "
        f"{datetime.date.today().isoformat()}.<br>{provenance(stats)}.</p>",
        "<h2>Does the static friction model change channel-flow statistics?</h2>", _claims(claims),
        _claims_answer(claims), _answer(agreement),
        "<h3>The paper's parameters and these runs'</h3>", _parameters(stats, _departure_effects(softening, preset)),
        _price(softening, preset),
        "<h2>Is this the paper's flow?</h2>", _regime(stats), _scene_pictures(figures),
        "<h2>Margins</h2>", _margins(agreement, stats),
        "<h2>Calibration</h2>", _false_alarms(agreement),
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
        "errors that reached it is the 'FP plateau' column). Across replicas, where the replica means scatter "
        "beyond those errors (one chi-square test over a profile's bins, at 10 %), every bin's error is scaled "
        "by the excess.</p>",
        _beds(stats),
        verification_section(verification),
        "<h2>Appendix: every verdict</h2>",
        "<p>Each row: the difference a &minus; b of one quantity, the interval that decided its verdict (90 %; "
        "for a profile's <b>different</b> and <b>inconclusive</b> the Bonferroni level over its bins, in "
        "brackets), the margin, and the verdict: <b>equivalent</b> (every bin's 90 % interval wholly inside "
        "&plusmn;margin), <b>different</b> (a bin's interval wholly beyond the margin), <b>inconclusive</b> (it "
        "straddles the margin; the factor says about how much more replicas or flow time would decide). "
        "<b>nonzero</b>: the interval excludes 0, whatever its size. The full table is agreement.csv.</p>",
        _agreement(agreement, provisional), *[_figure(f) for f in pick["verdicts-"]],
        *(["<h2>Appendix: every engine and law (Figs. 13 and 14)</h2>"] + [_figure(f) for f in every_model]
          if every_model else []),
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
