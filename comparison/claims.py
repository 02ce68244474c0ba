"""Appendix A's statements as tests (Goetsch & Regele 2015), each judged by a rule written before the runs
(docs/appendix-a-verdicts.md, "Claims"): `supported`, `contradicted` or `inconclusive`, and `provisional` where the
calibration of a case the claim reads fails (comparison/calibration.py).

The rules read agreement.csv's rows (each the deciding interval against the margin) and, for the statements about
the walls, the outermost bins of the same statistics judged the same way (agreement.compare_cases with `wall_bins`).
C1-C3 are judged on Fig. 12's sweep pairs, C4-C6 on each model pair: the paper's own pair and the within-engine
pairs. C6's cost reads a bench CSV (granval bench): warm, idle-machine time per particle-step of each model, and
memory per particle from its memory-static and memory-history rows (`bytes_per_particle`: the growth of one engine
process's peak resident memory between two bed sizes, per particle, studies/bench.memory_rows); without them the
Numba engine's memory is its own estimate (granval/limits.py, in each Numba run's statistics) and the peers' is not
measured.
"""
from __future__ import annotations

import numpy as np
import pandas as pd

from granval.comparison.agreement import compare_cases, populated_bins, wall_bins

VELOCITIES = ("v_mean", "u_mean", "v_fluct", "u_fluct")
COLUMNS = ["claim", "statement", "pair", "quantity", "rule", "measured", "ci_low", "ci_high", "verdict",
           "provisional"]

STATEMENTS = {
    "C1": "mu has the most pronounced effect on <v>, and decreasing mu increases |<v>| (Fig. 12)",
    "C2": "decreasing mu increases u' at the walls (Fig. 12)",
    "C3": "e from 0.9 to 1.0 has a negligible effect on the velocity profiles",
    "C4": "in the smooth channel v' is larger with the full linear model (Fig. 13)",
    "C5": "apart from C4, the only significant difference between the models is <v> at the walls of the rough "
          "channel (Fig. 14)",
    "C6": "in general the two models are roughly equivalent, and the full model costs more time and memory",
}
RULES = {
    "C1": "supported: <v> different with |<v>| larger at the lower mu, and its |difference| surely above every "
          "other velocity quantity's (interval against interval); contradicted: <v> equivalent, different the "
          "other way, or another velocity quantity's |difference| surely above <v>'s",
    "C2": "on the outermost bins: supported: u' different, larger at the lower mu; contradicted: equivalent, or "
          "different and smaller",
    "C3": "supported: every resolvable velocity quantity equivalent; contradicted: any different; measured: the "
          "one reaching furthest",
    "C4": "a = static, b = full: supported: v' different with b larger; contradicted: equivalent, or different "
          "with a larger",
    "C5": "on the rough channel's outermost bins: supported: <v> different and no other resolvable row of the pair "
          "(but C4's) different; contradicted: <v> at the walls equivalent, or another such row different",
    "C6": "supported: no resolvable row of the pair different but C4's and C5's, and at least half of them "
          "equivalent; contradicted: another row different; measured: the share equivalent",
    "C6-time": "full / static time per particle-step (warm, idle machine, one core): supported above 1.05, "
               "contradicted below 0.95",
    "C6-memory": "full / static memory per particle, each engine's own (the bench's memory rows: the growth of "
                 "the peak resident memory of the engine's one process from the lowest fifth of ten bench beds "
                 "side by side to all ten, per particle added, at rest in one box, one worker; without them the "
                 "Numba engine's estimate of its arrays, granval/limits.py, and the peers' not measured): "
                 "supported above 1.05, contradicted below 0.95",
}


def _row(claim, pair, quantity, rule_key, measured, lo, hi, verdict, provisional):
    return dict(claim=claim, statement=STATEMENTS[claim], pair=pair, quantity=quantity, rule=RULES[rule_key],
                measured=measured, ci_low=lo, ci_high=hi, verdict=verdict, provisional=bool(provisional))


def _distance(lo, hi):
    """The interval's (nearest, furthest) distance from 0."""
    near = lo if lo > 0 else (-hi if hi < 0 else 0.0)
    return near, max(abs(lo), abs(hi))


def _one(table, case, pair, quantity):
    rows = table[(table["case"] == case) & (table["pair"] == pair) & (table["quantity"] == quantity)]
    return None if rows.empty else rows.iloc[0]


def _resolvable(row) -> bool:
    return "resolvable" not in row or str(row["resolvable"]).lower() == "true"


def _tags(pair: str, base_tag: str):
    a, b = pair.split(" vs ")
    return (f"{base_tag}-{a}", base_tag) if b == "base" else (a, b)


def _walls(runs, pair, quantity, margins, base_tag):
    a, b = _tags(pair, base_tag)
    if a not in runs or b not in runs:
        return None
    populated = populated_bins(runs[a] + runs[b], quantity)
    found = compare_cases(runs[a], runs[b], quantities=(quantity,), margins=margins,
                          where=lambda x: wall_bins(x, populated))
    return found[0] if found else None


def _c1(table, case, pair, runs, base_tag, provisional):
    v = _one(table, case, pair, "v_mean")
    if v is None:
        return None
    base = runs.get(base_tag)
    sign = -1.0 if base is None else float(np.sign(np.nanmean(base[0]["estimates"]["v_mean"]["value"])))
    v_near, v_far = _distance(v["ci_low"], v["ci_high"])
    others = [_one(table, case, pair, q) for q in VELOCITIES[1:]]
    others = [r for r in others if r is not None]
    far_others = [_distance(r["ci_low"], r["ci_high"])[1] for r in others]
    near_others = [_distance(r["ci_low"], r["ci_high"])[0] for r in others]
    faster = np.sign(v["difference"]) == sign
    if v["verdict"] == "equivalent" or (v["verdict"] == "different" and not faster) or \
            any(n > v_far for n in near_others):
        verdict = "contradicted"
    elif v["verdict"] == "different" and faster and all(v_near > f for f in far_others):
        verdict = "supported"
    else:
        verdict = "inconclusive"
    return _row("C1", pair, "v_mean", "C1", v["difference"], v["ci_low"], v["ci_high"], verdict, provisional)


def _signed(j, sign, claim, pair, quantity, rule, provisional, name=None):
    """supported: different with sign(d) == sign; contradicted: equivalent or different the other way."""
    if j is None:
        return _row(claim, pair, name or quantity, rule, np.nan, np.nan, np.nan, "inconclusive", provisional)
    if j.verdict == "different":
        verdict = "supported" if np.sign(j.difference) == sign else "contradicted"
    else:
        verdict = "contradicted" if j.verdict == "equivalent" else "inconclusive"
    return _row(claim, pair, name or quantity, rule, j.difference, j.ci_low, j.ci_high, verdict, provisional)


class _Row:
    """An agreement.csv row read like a Judgement."""
    def __init__(self, row):
        self.difference, self.ci_low, self.ci_high, self.verdict = (row["difference"], row["ci_low"],
                                                                     row["ci_high"], row["verdict"])


def _ratio(bench: pd.DataFrame | None, engine: str) -> float:
    """full / static time per particle-step of one engine, from the one-worker rates; the channel scene where
    measured, else the bed."""
    if bench is None:
        return np.nan
    rows = bench[(bench["engine"] == engine) & (bench["workers"] == 1)] if "workers" in bench else bench[
        bench["engine"] == engine]
    for where in ("channel", "bed"):
        s, h = rows[rows["scene"] == f"{where}-static"], rows[rows["scene"] == f"{where}-history"]
        if len(s) and len(h):
            return float(s["particle_steps_per_s"].iloc[0] / h["particle_steps_per_s"].iloc[0])
    return np.nan


def _memory_measured(bench: pd.DataFrame | None, engine: str) -> tuple[float, str]:
    """(full / static, what) of one engine's measured memory per particle: the bench's memory-history and
    memory-static rows' `bytes_per_particle`; (nan, "") without both."""
    if bench is None or "bytes_per_particle" not in bench.columns:
        return np.nan, ""
    rows = bench[bench["engine"] == engine]
    static, full = (pd.to_numeric(rows.loc[rows["scene"] == f"memory-{model}", "bytes_per_particle"],
                                  errors="coerce").dropna() for model in ("static", "history"))
    if not len(static) or not len(full):
        return np.nan, ""
    static, full = float(static.iloc[0]), float(full.iloc[0])
    what = (f"memory per particle (measured: peak resident memory, its growth between two bed sizes; {full:.0f} "
            f"against {static:.0f} B)")
    if not (static > 0 and full > 0):
        return np.nan, what + ", not a size's cost: a slope at or below zero"
    return full / static, what


def _numba_estimate(runs_by_case: dict, cases) -> tuple[str, float, float] | None:
    """(case, full, static) bytes per particle the Numba engine's own estimate of its arrays gives (granval/limits.py,
    stored per run as `numba_bytes_per_particle`: the history springs and their copies cost more), from the first
    channel case with both models; None without."""
    for case in cases:
        runs = runs_by_case.get(case, {})
        static, full = ([r["info"].get("numba_bytes_per_particle") for r in runs.get(tag, [])[:1]]
                        for tag in ("numba-static", "numba-history"))
        if static and full and static[0] and full[0]:
            return case, float(full[0]), float(static[0])
    return None


def _memory(bench: pd.DataFrame | None, runs_by_case: dict, cases, engine: str) -> tuple[float, str]:
    """(full / static, what) of one engine's memory per particle: measured by the bench (the Numba engine's
    estimate beside it), else the Numba engine's estimate; a peer's is then not measured."""
    ratio, what = _memory_measured(bench, engine)
    estimate = _numba_estimate(runs_by_case, cases) if engine == "numba" else None
    if what:
        if estimate is not None:
            case, full, static = estimate
            what = what[:-1] + f"; granval/limits.py computes {full:.0f} against {static:.0f} B, {case})"
        return ratio, what
    if estimate is not None:
        case, full, static = estimate
        return full / static, f"memory per particle (Numba's estimate, {case}: {full:.0f} against {static:.0f} B)"
    if engine == "numba":
        return np.nan, "memory per particle (no estimate among the runs, no memory rows in the bench)"
    return np.nan, "memory per particle (not measured: the bench has no memory-static and memory-history rows)"


def _cost_verdict(ratio: float) -> str:
    if not np.isfinite(ratio):
        return "inconclusive"
    return "supported" if ratio > 1.05 else ("contradicted" if ratio < 0.95 else "inconclusive")


def judge_claims(table: pd.DataFrame, runs_by_case: dict, margins: dict, *, model_pairs, sweep_case: str | None,
                 smooth: str = "channel_smooth", rough: str = "channel_rough", base_tag: str = "numba-static",
                 failing: set = frozenset(), bench: pd.DataFrame | None = None) -> pd.DataFrame:
    """claims.csv: C1-C6 (COLUMNS) from agreement.csv's rows, the statistics by case (case -> tag -> replicas),
    the margins that judged them, the model pairs (the paper's first), the case of Fig. 12's sweep, the cases
    whose calibration fails and an optional bench table."""
    out = []
    if sweep_case is not None:
        runs = runs_by_case.get(sweep_case, {})
        prov = sweep_case in failing
        for pair in ("mu0 vs base", "mu0.05 vs base"):
            row = _c1(table, sweep_case, pair, runs, base_tag, prov)
            if row is not None:
                out.append(row)
        for pair in ("mu0 vs base", "mu0.05 vs base"):
            if _one(table, sweep_case, pair, "u_fluct") is not None:
                out.append(_signed(_walls(runs, pair, "u_fluct", margins, base_tag), 1.0, "C2", pair,
                                   "u_fluct", "C2", prov, "u_fluct at the walls"))
        for pair in ("e0.9 vs base", "e1 vs base"):
            rows = [r for r in (_one(table, sweep_case, pair, q) for q in VELOCITIES) if r is not None]
            if not rows:
                continue
            judged = [r for r in rows if _resolvable(r)]
            if any(r["verdict"] == "different" for r in judged):
                verdict = "contradicted"
            elif judged and all(r["verdict"] == "equivalent" for r in judged):
                verdict = "supported"
            else:
                verdict = "inconclusive"
            with np.errstate(invalid="ignore", divide="ignore"):
                shown = judged or [r for r in rows if r["margin"] > 0] or rows
                far = max(shown, key=lambda r: _distance(r["ci_low"], r["ci_high"])[1] / r["margin"])
            name = f"{far['quantity']} (the furthest of " + ", ".join(r["quantity"] for r in shown) + ")"
            out.append(_row("C3", pair, name, "C3", far["difference"], far["ci_low"], far["ci_high"], verdict, prov))
    both = smooth in failing or rough in failing
    for pair in model_pairs:
        rows = table[(table["pair"] == pair) & table["case"].isin([smooth, rough])]
        if rows.empty:
            continue
        c4 = _one(table, smooth, pair, "v_fluct")
        if c4 is not None:
            out.append(_signed(_Row(c4), -1.0, "C4", pair, "v_fluct", "C4", smooth in failing))
        walls = _walls(runs_by_case.get(rough, {}), pair, "v_mean", margins, base_tag)
        judged = rows[[_resolvable(r) for _, r in rows.iterrows()]]
        exempt = ((judged["case"] == smooth) & (judged["quantity"] == "v_fluct")) | \
                 ((judged["case"] == rough) & (judged["quantity"] == "v_mean"))
        other_different = bool((judged.loc[~exempt, "verdict"] == "different").any())
        if walls is not None:
            if walls.verdict == "equivalent" or other_different:
                verdict = "contradicted"
            else:
                verdict = "supported" if walls.verdict == "different" else "inconclusive"
            out.append(_row("C5", pair, "v_mean at the walls (rough)", "C5", walls.difference, walls.ci_low,
                            walls.ci_high, verdict, both))
        share = float((judged["verdict"] == "equivalent").mean()) if len(judged) else np.nan
        if other_different:
            verdict = "contradicted"
        else:
            verdict = "supported" if len(judged) and share >= 0.5 else "inconclusive"
        out.append(_row("C6", pair, f"all ({len(judged)} resolvable rows)", "C6", share, np.nan, np.nan, verdict,
                        both))
    # the cost, each engine's full against its static model; LAMMPS where the bench measured it
    lammps = bench is not None and (bench["engine"] == "lammps").any()
    for engine in ("numba", "liggghts") + (("lammps",) if lammps else ()):
        pair = f"{engine}-history vs {engine}-static"
        ratio = _ratio(bench, engine)
        out.append(_row("C6", pair, "time per particle-step", "C6-time", ratio, np.nan, np.nan,
                        _cost_verdict(ratio), False))
        ratio, what = _memory(bench, runs_by_case, (smooth, rough), engine)
        out.append(_row("C6", pair, what, "C6-memory", ratio, np.nan, np.nan, _cost_verdict(ratio), False))
    table = pd.DataFrame(out, columns=COLUMNS)
    return table.sort_values("claim", kind="stable").reset_index(drop=True)     # each claim's rows together
