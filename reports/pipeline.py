"""The make pipeline's steps after the runs, `granval` subcommands (granval.cli mounts `add_steps`): `granval
stats --json` (this module's `stats`), `figure|verdicts|agreement|claims|report|pdf`, for Section 4's curtain
`curtain-stats|curtain-figure|curtain-report`, and for Section 4.3 (Figs. 9-11) `soft-stats|soft-errors|
section43-figure`. `python -m granval.reports.pipeline STEP` runs the same steps on their own.

Each step reads files and writes one file (renamed into place when complete), so make's timestamps decide what is
redone. Runs are named runs/<preset>/<case>.<tag>.h5 (reports/appendix_a.py).
"""
from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd

from granval.integrity import written_whole
from granval.reports.appendix_a import (LABELS, PAIRS, PAPER_PAIR, SWEEP_BASE, WITHIN_ENGINE, pair_name, parse_name,
                                        replica_pairs, sweep_label, sweep_pairs)


def stats(args):
    from granval.comparison.runstats import run_statistics, write_statistics
    write_statistics(run_statistics(args.run, args.preset), args.out)
    print(f"wrote {args.out}")


def _load(paths):
    from granval.comparison.runstats import read_statistics
    return [(parse_name(p), read_statistics(p)) for p in paths]


def by_tag(runs) -> dict[str, list[dict]]:
    """The loaded statistics grouped by tag: tag -> the replicas' statistics, in replica order."""
    out: dict[str, list] = {}
    for (_, replica, tag), s in sorted(runs, key=lambda item: item[0][1]):
        out.setdefault(tag, []).append(s)
    return out


def figure(args):
    import matplotlib.pyplot as plt

    from granval.comparison.agreement import pooled_profile
    from granval.comparison.figures import profile_figure, sweep_figure, verdict_figure
    with written_whole(args.out, keep_suffix=True) as partial:
        if args.kind == "verdicts":
            table = pd.read_csv(args.stats[0])
            if args.case:
                table = table[table["case"] == args.case]
            fig = verdict_figure(table, out=partial, title=args.title)
        else:
            runs = _load(args.stats)
            tags = by_tag(runs)
            if args.kind in ("matrix", "matrix-all"):
                profiles = matrix_profiles(tags, paper_only=args.kind == "matrix")
                fig = profile_figure(profiles, experiment=args.experiment, out=partial, title=args.title, dodge=0.02)
            elif args.kind == "sweep":
                profiles = {sweep_label(tag, r[0]["info"]): pooled_profile(r) for tag, r in tags.items()}
                fig = sweep_figure(profiles, experiment=args.experiment, out=partial, title=args.title)
            else:
                fig = rose_tanaka(runs, out=partial, title=args.title)
        plt.close(fig)
    print(f"wrote {args.out}")


def matrix_profiles(tags: dict[str, list[dict]], *, paper_only: bool) -> dict:
    """Legend label -> replica-pooled profile of each tag: Figs. 13-14 as the paper draws them (`paper_only`: its
    two series, the paper's code with its static law and LIGGGHTS with the full linear model, PAPER_PAIR), or
    every engine and law (the report's appendix figure)."""
    from granval.comparison.agreement import pooled_profile
    chosen = [t for t in PAPER_PAIR.split(" vs ") if t in tags] if paper_only else list(tags)
    if not chosen:
        raise ValueError(f"none of the paper's pair ({PAPER_PAIR}) is among the statistics given: "
                         f"{', '.join(tags) or 'none'}")
    return {f"{LABELS.get(tag, tag)} ({len(tags[tag])} repl. pooled)": pooled_profile(tags[tag]) for tag in chosen}


def rose_tanaka(runs, *, out, title=None):
    """Fig. 2: m-dot of runs at several hopper angles with Eq. 19 fitted to the two largest; prints A and how far
    each run lies from the fit (the relation holds for alpha >~ 45 deg, the mass-flow regime)."""
    from granval.comparison.drain import rose_tanaka_factor, rose_tanaka_figure, rose_tanaka_fit
    alpha = np.array([s["info"]["angle"] for _, s in runs], float)
    rate = np.array([s["flow"]["rate"] for _, s in runs])
    err = np.array([s["flow"]["err"] for _, s in runs])
    a = rose_tanaka_fit(alpha, rate)
    print(f"Eq. 19 fit to the two largest alpha: A = {a:.4g} kg/s (the paper: 0.149 kg/s)")
    for al, r, e in sorted(zip(alpha, rate, err)):
        print(f"  alpha = {al:5.1f} deg: m-dot = {r:.4g} +- {e:.2g} kg/s, Eq. 19 gives {a * rose_tanaka_factor(al):.4g} "
              f"({100 * (r / (a * rose_tanaka_factor(al)) - 1):+.1f} %)")
    return rose_tanaka_figure(alpha, rate, err, a, title=title or "", out=out)


def _mean_info(runs: list[dict], key: str) -> float:
    """Mean of a run fact over replicas (run_seconds: the warm stepping, the JIT compile excluded), NaN if absent."""
    values = [float(r["info"][key]) for r in runs if r["info"].get(key) is not None]
    return float(np.mean(values)) if values else float("nan")


def sweep_margins(cases: dict[str, dict[str, list[dict]]]):
    """The margins (comparison/margins.py) from the case holding Fig. 12's sweep (tag -> replicas), and that case;
    the explicit fallback (None) where no case has one."""
    from granval.comparison.margins import sensitivity_margins
    for case, runs in cases.items():
        if sweep_pairs(runs) and SWEEP_BASE in runs:
            return sensitivity_margins(runs, SWEEP_BASE, case), case
    return sensitivity_margins(None), None


AGREEMENT_COLUMNS = ["case", "pair", "kind", "quantity", "difference", "ci_low", "ci_high", "margin", "verdict",
                     "x_over_W", "bins", "dof", "more_data", "replicas_a", "replicas_b", "run_seconds_a",
                     "run_seconds_b", "compile_seconds_a", "compile_seconds_b", "plateau", "question", "nonzero",
                     "level", "margin_low", "margin_high", "zero_coverage", "half_width", "margin_origin",
                     "resolvable", "margin_fraction", "margin_scale"]


def agreement_table(stats_by_run: list) -> pd.DataFrame:
    """agreement.csv: one row per (case, pair, quantity) with the difference, the interval that decided (and its
    level), the margin and the verdict (comparison/equivalence.py), for the matrix pairs, Fig. 12's sweep pairs and
    every replica pair; `resolvable` from comparison/margins.py's `resolution`."""
    from granval.comparison.agreement import compare_cases, compare_replicas, plateau_fraction
    from granval.comparison.margins import resolution
    cases: dict[str, dict[str, dict[int, dict]]] = {}
    for (case, replica, tag), s in stats_by_run:
        cases.setdefault(case, {}).setdefault(tag, {})[replica] = s
    by_case = {case: {tag: [reps[k] for k in sorted(reps)] for tag, reps in tags.items()}
               for case, tags in cases.items()}
    margins, _ = sweep_margins(by_case)
    rows = []

    def add(case, name, kind, question, a, b, judgements):
        for j in judgements:
            rows.append(dict(case=case, pair=name, kind=kind, quantity=j.quantity, difference=j.difference,
                             ci_low=j.ci_low, ci_high=j.ci_high, margin=j.margin, verdict=j.verdict,
                             x_over_W=j.x_over_W, bins=j.bins, dof=j.dof, more_data=j.more_data,
                             replicas_a=len(a), replicas_b=len(b),
                             run_seconds_a=_mean_info(a, "run_seconds"), run_seconds_b=_mean_info(b, "run_seconds"),
                             compile_seconds_a=_mean_info(a, "compile_seconds"),
                             compile_seconds_b=_mean_info(b, "compile_seconds"),
                             plateau=0.5 * (plateau_fraction(a, j.quantity) + plateau_fraction(b, j.quantity)),
                             question=question, nonzero=j.nonzero, level=j.level, margin_low=j.margin_low,
                             margin_high=j.margin_high, zero_coverage=j.zero_coverage, half_width=j.half_width,
                             margin_origin=margins[j.quantity].origin,
                             margin_fraction=margins[j.quantity].fraction, margin_scale=margins[j.quantity].scale))

    for case, runs in by_case.items():
        for pair in list(PAIRS) + sweep_pairs(runs):
            if pair.a in runs and pair.b in runs:
                a, b = runs[pair.a], runs[pair.b]
                add(case, pair_name(pair), pair.kind, pair.question, a, b, compare_cases(a, b, margins=margins))
        for tag, reps in sorted(cases[case].items()):
            order = sorted(reps)
            for i, k in replica_pairs(reps):
                one = runs[tag]
                add(case, f"{tag} r{i} vs r{k}", "replica", "one case, two independent replicas", [reps[i]],
                    [reps[k]], compare_replicas(one, order.index(i), order.index(k), margins=margins))
    table = pd.DataFrame(rows, columns=AGREEMENT_COLUMNS)
    if len(table):
        res = resolution(table).set_index(["case", "quantity"])["resolvable"]
        table["resolvable"] = [bool(res.get((c, q), False)) for c, q in zip(table["case"], table["quantity"])]
    return table


def agreement(args):
    table = agreement_table(_load(args.stats))
    with written_whole(args.out) as partial:
        table.to_csv(partial, index=False, float_format="%.4g")
    print(f"wrote {args.out}")


def false_alarms(table: pd.DataFrame) -> dict:
    """The replica pairs' false-alarm count and rate with its Clopper-Pearson interval (comparison/calibration.py:
    the one computation the report and this step share)."""
    from granval.comparison.calibration import overall
    return overall(table)


def claims_table(stats_by_run: list, table: pd.DataFrame, bench: pd.DataFrame | None = None) -> pd.DataFrame:
    """claims.csv (comparison/claims.py): C1-C6 on the sweep pairs and on the paper's pair and the within-engine
    pairs, provisional where a case's calibration fails."""
    from granval.comparison.calibration import failing_cases
    from granval.comparison.claims import judge_claims
    by_case: dict[str, dict[str, list]] = {}
    for (case, replica, tag), s in sorted(stats_by_run, key=lambda item: item[0][1]):
        by_case.setdefault(case, {}).setdefault(tag, []).append(s)
    margins, sweep_case = sweep_margins(by_case)
    return judge_claims(table, by_case, margins, model_pairs=(PAPER_PAIR,) + WITHIN_ENGINE, sweep_case=sweep_case,
                        failing=failing_cases(table), bench=bench)


def claims(args):
    bench = pd.read_csv(args.bench) if args.bench else None
    table = claims_table(_load(args.stats), pd.read_csv(args.agreement), bench)
    with written_whole(args.out) as partial:
        table.to_csv(partial, index=False, float_format="%.4g")
    for r in table.itertuples():
        print(f"  {r.claim} {r.pair:40s} {r.quantity:32s} {r.measured:+.3g} [{r.ci_low:+.3g}, {r.ci_high:+.3g}]: "
              f"{r.verdict}{' (provisional)' if r.provisional else ''}")
    print(f"wrote {args.out}")


def verdicts(args):
    table = pd.read_csv(args.agreement)
    for kind, rows in table[table["kind"] != "replica"].groupby("kind", sort=False):
        print(f"{kind}:")
        for r in rows.itertuples():
            print(f"  {r.case:22s} {r.pair:50s} {r.quantity:15s} {r.difference:+.3g} [{r.ci_low:+.3g}, "
                  f"{r.ci_high:+.3g}] margin {r.margin:.3g}: {r.verdict}"
                  f"{', nonzero' if str(r.nonzero).lower() == 'true' else ''}"
                  f"{'' if str(getattr(r, 'resolvable', True)).lower() == 'true' else ' (not resolvable)'}")
    from granval.comparison.calibration import calibration
    fa = false_alarms(table)
    if fa["rows"]:
        print(f"replica pairs: {fa['different']} of {fa['rows']} rows 'different' ({fa['rate']:.1%}, 90 % interval "
              f"{fa['rate_low']:.1%}-{fa['rate_high']:.1%}; the verdicts allow 10 %)")
        for r in calibration(table).itertuples():
            print(f"  {r.case}: {r.different} of {r.rows} different ({r.rate:.1%} [{r.rate_low:.1%}, "
                  f"{r.rate_high:.1%}]), zero covered by {r.coverage:.1%} of {r.bins} bins' 90 % intervals "
                  f"[{r.coverage_low:.1%}, {r.coverage_high:.1%}]: {'met' if r.met else 'NOT met: provisional'}")


def report(args):
    from granval.reports.html import write_report
    out = write_report(Path(args.out), preset=args.preset, stats=_load(args.stats), figures=args.figures,
                       agreement=pd.read_csv(args.agreement),
                       claims=pd.read_csv(args.claims) if args.claims else None, bench=args.bench, experiment=args.experiment,
                       accuracy=args.accuracy, verification=args.verification,
                       softening=read_softening(args.softening) if args.softening else None)
    print(f"wrote {out}")


def curtain_stats(args):
    from granval.comparison.curtain import run_curtain_statistics
    from granval.comparison.runstats import write_statistics
    write_statistics(run_curtain_statistics(args.run), args.out)
    print(f"wrote {args.out}")


CURTAIN_FIGURES = {"fig6": ("beta", None), "fig7": ("field", ("u_mean", "v_mean")),
                   "fig8": ("field", ("u_std", "v_std")), "width": ("width", None)}


def curtain_figure(args):
    """Fig. 6 (beta against x), Figs. 7-8 (maps of <u>, <v> and u', v'), width and centreline beta against y."""
    import matplotlib.pyplot as plt

    from granval.comparison.curtain_figures import beta_figure, field_figure, width_figure
    from granval.comparison.runstats import read_statistics
    stats = read_statistics(args.stats)
    kind, quantities = CURTAIN_FIGURES[args.kind]
    with written_whole(args.out, keep_suffix=True) as partial:
        if kind == "beta":
            fig = beta_figure(stats, out=partial, title=args.title)
        elif kind == "field":
            fig = field_figure(stats, quantities, out=partial, title=args.title)
        else:
            fig = width_figure(stats, out=partial, title=args.title)
        plt.close(fig)
    print(f"wrote {args.out}")


def curtain_report(args):
    from granval.comparison.runstats import read_statistics
    from granval.reports.curtain import write_curtain_report
    out = write_curtain_report(Path(args.out), preset=args.preset, stats=read_statistics(args.stats),
                               figures=args.figures, kn_study=[read_statistics(p) for p in args.kn or []],
                               soft=read_soft_table(args.soft) if args.soft else None,
                               drain=json.loads(Path(args.drain).read_text()) if args.drain else None,
                               resolved=pd.read_csv(args.resolved, keep_default_na=False) if args.resolved else None,
                               curtain_drain=json.loads(Path(args.curtain_drain).read_text())
                               if args.curtain_drain else None)
    print(f"wrote {out}")


def soft_stats(args):
    from granval.comparison.runstats import write_statistics
    from granval.comparison.soft import run_exit_statistics
    write_statistics(run_exit_statistics(args.run), args.out)
    print(f"wrote {args.out}")


SOFT_COLUMNS = ["run", "reference", "tag", "engine", "tangential", "judged_against", "replicas", "model_reference",
                "k_n", "N", "angle", "free_particles", "steps", "dt", "run_seconds", "compile_seconds",
                "particle_steps_per_s", "settled_at_rest", "settled_max_speed", "bed_height", "bed_low"]


def soft_table(reference: dict, runs: list[dict]) -> pd.DataFrame:
    """Fig. 10's table: one row per tag (the reference first), m-dot, <v>, beta below the exit with their errors,
    the replicas pooled and each tag against the reference of its own friction model (comparison/soft.py
    `ladder_rows`: the percent error, its standard error and 90 % interval), and each tag's cost."""
    from granval.comparison.noise import EXIT_QUANTITIES
    from granval.comparison.soft import ladder_rows
    columns = SOFT_COLUMNS + [f"{q}{suffix}" for q in EXIT_QUANTITIES
                              for suffix in ("", "_se", "_error", "_error_se", "_error_lo", "_error_hi")]
    return pd.DataFrame(ladder_rows(reference, runs), columns=columns)


def read_soft_table(path) -> pd.DataFrame:
    table = pd.read_csv(path)
    missing = [c for c in ("reference", "k_n", "run_seconds", "beta_error", "v_mean_error") if c not in table]
    if missing:
        raise ValueError(f"{path}: not a soft-errors table (no column {missing[0]})")
    table["reference"] = table["reference"].astype(bool)
    return table


def soft_errors(args):
    from granval.comparison.runstats import read_statistics
    table = soft_table(read_statistics(args.reference), [read_statistics(p) for p in args.runs])
    with written_whole(args.out) as partial:
        table.to_csv(partial, index=False, float_format="%.6g")
    for r in table.itertuples():
        print(f"  k_n = {r.k_n:g}, N = {r.N:g}{' (reference)' if r.reference else ''}: m-dot {r.mass_flow_rate_error:+.1f} "
              f"+- {r.mass_flow_rate_error_se:.1f} %, <v> {r.v_mean_error:+.1f} +- {r.v_mean_error_se:.1f} %, beta "
              f"{r.beta_error:+.1f} +- {r.beta_error_se:.1f} %; {r.run_seconds:.1f} s")
    print(f"wrote {args.out}")


def softest(table: pd.DataFrame) -> pd.Series:
    """The N = 15 run with the softest beads, of the paper's engine and model where the table has others: the
    paper scales Fig. 11 by its errors."""
    runs = table[~table["reference"]]
    if "model_reference" in runs:
        runs = runs[~runs["model_reference"].astype(bool)]
    if "tangential" in runs and (paper := runs[(runs["engine"] == "numba") & (runs["tangential"] == "static")
                                               & ~runs["tag"].str.contains("law")
                                               & ~runs["tag"].str.split("-").apply(lambda w: "rk2" in w)]).shape[0]:
        runs = paper         # Verlet's, as the curtain steps (an RK2 point shares the softest k_n)
    if not len(runs):
        raise ValueError("the soft-errors table has no run besides the reference")
    return runs.sort_values("k_n", kind="stable").iloc[0]


def section43_figure(args):
    """Fig. 9 (k_n study), Fig. 10 (soft-particle errors and cost), Fig. 11 (beta scaled by the errors)."""
    import matplotlib.pyplot as plt

    from granval.comparison.curtain_figures import kn_figure, scaled_figure, soft_figure
    from granval.comparison.runstats import read_statistics
    from granval.comparison.soft import scaled_curtain
    with written_whole(args.out, keep_suffix=True) as partial:
        if args.kind == "fig9":
            fig = kn_figure([read_statistics(p) for p in args.inputs], out=partial, title=args.title)
        elif args.kind == "fig10":
            fig = soft_figure(read_soft_table(args.inputs[0]), out=partial, title=args.title)
        else:
            stats, worst = read_statistics(args.inputs[0]), softest(read_soft_table(args.inputs[1]))
            scaled = scaled_curtain(stats, worst["beta_error"] / 100.0, worst["v_mean_error"] / 100.0)
            fig = scaled_figure(stats, scaled, out=partial, title=args.title)
        plt.close(fig)
    print(f"wrote {args.out}")


def softening_errors(args):
    """runs/<preset>/softening-errors.csv: the six Appendix A quantities' errors of each softened preset's (k_n, N)
    against the resolved reference, both friction models, with intervals from the replicas and each row's cost."""
    from granval.comparison.runstats import read_statistics
    from granval.comparison.soft import SOFTENING_COLUMNS, softening_rows
    from granval.studies.accuracy import with_cost
    prices = dict(_price(p) for p in args.price or [])
    rows = with_cost(softening_rows([read_statistics(p) for p in args.stats], prices), args.bench)
    columns = list(SOFTENING_COLUMNS) + ["cost_h_per_simulated_s", "cost_source", "error_se", "value", "value_se"]
    with written_whole(args.out) as partial:
        pd.DataFrame(rows, columns=columns).to_csv(partial, index=False, float_format="%.6g")
    for r in rows:
        if r["role"] != "reference":
            print(f"  {r['case']} {r['tag']} ({r['preset'] or r['role']}): {r['quantity']} {r['error_percent']:+.1f} % "
                  f"[{r['ci_low']:+.1f}, {r['ci_high']:+.1f}]")
    print(f"wrote {args.out}")


def _price(text: str) -> tuple[str, str]:
    tag, sep, preset = text.partition("=")
    if not sep or not tag or not preset:
        raise ValueError(f"--price {text!r}: expected TAG=PRESET (the preset whose k_n and N the tag runs)")
    return tag, preset


def read_softening(path) -> list[dict]:
    """The rows of a softening-errors.csv, numbers as numbers; ValueError naming the file where it is not one."""
    from granval.comparison.soft import SOFTENING_COLUMNS
    table = pd.read_csv(path, keep_default_na=False, na_values=["nan", "NaN"])
    missing = [c for c in (*SOFTENING_COLUMNS, "cost_h_per_simulated_s") if c not in table]
    if missing:
        raise ValueError(f"{path}: not a softening-errors table (no column {missing[0]})")
    return table.to_dict(orient="records")


def cheapest_within(args):
    """cheapest-within-5.csv: per case and friction model the cheapest setting whose every quantity is within 5 %."""
    from granval.studies.accuracy import CHEAPEST_COLUMNS, cheapest_table
    rows = cheapest_table(read_softening(args.table), args.limit)
    with written_whole(args.out) as partial:
        pd.DataFrame(rows, columns=list(CHEAPEST_COLUMNS)).to_csv(partial, index=False, float_format="%.6g")
    for r in rows:
        print(f"  {r['case']} {r['tangential']}: k_n >= {r['normal_stiffness']:g}, N >= {r['steps_per_collision']:g} "
              f"({r['within']}; worst {r['worst_quantity']} [{r['worst_ci_low']:+.1f}, {r['worst_ci_high']:+.1f}] %)")
    print(f"wrote {args.out}")


def resolved_n(args):
    """resolved-n.csv: per case, friction model, quantity and k_n the smallest N from which on the error's interval
    lies inside the Appendix A margin (agreement.csv's, else the fallback), or "not reached" (comparison/resolved.py)."""
    from granval.comparison.resolved import RESOLVED_COLUMNS, margin_percents
    from granval.comparison.resolved import resolved_n as resolve
    agreement = (pd.read_csv(args.agreement, keep_default_na=False, na_values=["nan", "NaN"]).to_dict(orient="records")
                 if args.agreement else None)
    rows = resolve(read_softening(args.table), margin_percents(agreement))
    table = pd.DataFrame(rows, columns=list(RESOLVED_COLUMNS))
    # N is a number or "not reached": written as 50, not 50.0, in its mixed column
    table["steps_per_collision"] = [n if isinstance(n, str) else f"{n:g}" for n in table["steps_per_collision"]]
    with written_whole(args.out) as partial:
        table.to_csv(partial, index=False, float_format="%.6g")
    for r in rows:
        n = r["steps_per_collision"]
        print(f"  {r['case']} {r['model']} {r['quantity']} k_n = {r['normal_stiffness']:g}: "
              f"{'N >= ' + format(n, 'g') if r['within'] == 'yes' else n} (error {r['error']:+.2f} % "
              f"[{r['ci_low']:+.2f}, {r['ci_high']:+.2f}] at N = {r['error_at']:g}, margin {r['margin']:.3g} %)")
    print(f"wrote {args.out}")


def accuracy_cost_figure(args):
    """Error against cost per simulated second for one scene of softening-errors.csv."""
    from granval.studies.accuracy import accuracy_cost_figure as draw
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    with written_whole(args.out, keep_suffix=True) as partial:
        draw(read_softening(args.table), args.case, partial)
    print(f"wrote {args.out}")


CHROMIUM_INSTALL = "apt-get install -y --no-install-recommends chromium poppler-utils"


def chromium() -> str:
    for name in ("chromium", "chromium-browser", "google-chrome"):
        if shutil.which(name):
            return shutil.which(name)
    raise SystemExit(f"granval: no headless Chromium to print the PDF with ({CHROMIUM_INSTALL}; make install-report-tools)")


def pdf(args):
    """The HTML printed by headless Chromium: the same page, paginated (A4, the report's print styles)."""
    html, out = Path(args.html).resolve(), Path(args.out)
    # a private profile: two prints may run at once (make -j2)
    with tempfile.TemporaryDirectory() as profile, written_whole(out, keep_suffix=True) as partial:
        subprocess.run([chromium(), "--headless", "--no-sandbox", "--disable-gpu", "--no-pdf-header-footer",
                        f"--user-data-dir={profile}", f"--print-to-pdf={partial}", html.as_uri()],
                       check=True, capture_output=True, timeout=300)
    print(f"wrote {out}")


def _step(fn):
    """A step as a `granval` subcommand: 0 when done, 2 with one line naming the file and why when an input is
    unreadable (a run, a statistics file, a CSV)."""
    def run(args) -> int:
        try:
            fn(args)
        except (OSError, ValueError) as err:
            print(f"granval: error: {err}", file=sys.stderr)
            return 2
        return 0
    run.__doc__ = fn.__doc__
    return run


def add_steps(sub, *, skip=()) -> None:
    """The steps as subcommands of `sub` (granval.cli mounts them on `granval`; `stats` is `granval stats
    --json` there, so it is skipped)."""
    def add_parser(name, **kw):
        # a skipped step gets a parser nobody reads: its options are declared once, here
        return argparse.ArgumentParser(prog=name, add_help=False) if name in skip else sub.add_parser(name, **kw)
    p = add_parser("stats", help="a run's profile, flow rate and facts to JSON")
    p.add_argument("run")
    p.add_argument("--preset", default="")
    p.add_argument("--out", required=True)
    p.set_defaults(func=_step(stats))
    p = add_parser("figure", help="Fig. 13/14 (matrix: the paper's pair; matrix-all: every engine and law), "
                                  "Fig. 12 (sweep), Fig. 2 (rose-tanaka) from stats; the verdicts' intervals "
                                  "(verdicts) from agreement.csv")
    p.add_argument("kind", choices=["matrix", "matrix-all", "sweep", "verdicts", "rose-tanaka"])
    p.add_argument("stats", nargs="+")
    p.add_argument("--experiment", help="digitized Natarajan et al. (1995) points (comparison/figures.py)")
    p.add_argument("--title")
    p.add_argument("--case", help="verdicts: only this case's rows")
    p.add_argument("--out", required=True)
    p.set_defaults(func=_step(figure))
    p = add_parser("verdicts", help="print agreement.csv's verdicts and the replica pairs' false-alarm rate")
    p.add_argument("agreement")
    p.set_defaults(func=_step(verdicts))
    p = add_parser("agreement", help="agreement.csv: differences, intervals, margins and verdicts of every pair")
    p.add_argument("stats", nargs="+")
    p.add_argument("--out", required=True)
    p.set_defaults(func=_step(agreement))
    p = add_parser("claims", help="claims.csv: Appendix A's statements C1-C6 judged from the statistics and "
                                  "agreement.csv (comparison/claims.py)")
    p.add_argument("stats", nargs="+")
    p.add_argument("--agreement", required=True)
    p.add_argument("--bench", help="optional granval bench CSV: C6's cost (warm rates, bytes_per_particle)")
    p.add_argument("--out", required=True)
    p.set_defaults(func=_step(claims))
    p = add_parser("report", help="the self-contained HTML report")
    p.add_argument("--preset", default="")
    p.add_argument("--stats", nargs="+", required=True)
    p.add_argument("--figures", nargs="+", default=[])
    p.add_argument("--agreement", required=True)
    p.add_argument("--claims", help="claims.csv of granval claims: the report's first table")
    p.add_argument("--bench", help="optional CSV: scene, engine, workers, particles, steps, wall_s, "
                                   "particle_steps_per_s")
    p.add_argument("--experiment")
    p.add_argument("--accuracy", help="optional accuracy.csv of granval accuracy (its .png beside it)")
    p.add_argument("--verification", help="optional folder of granval verify (its CSVs and figures)")
    p.add_argument("--softening", help="optional softening-errors.csv (make softening): the price of the preset's "
                                       "k_n, N and integrator in the parameters table")
    p.add_argument("--out", required=True)
    p.set_defaults(func=_step(report))
    p = add_parser("pdf", help="print the HTML report to PDF with headless Chromium")
    p.add_argument("html")
    p.add_argument("--out", required=True)
    p.set_defaults(func=_step(pdf))
    p = add_parser("curtain-stats", help="Section 4 statistics of a curtain run to JSON (comparison/curtain.py)")
    p.add_argument("run")
    p.add_argument("--out", required=True)
    p.set_defaults(func=_step(curtain_stats))
    p = add_parser("curtain-figure", help="the curtain's Fig. 6, 7, 8 or width/centreline beta from its JSON")
    p.add_argument("kind", choices=sorted(CURTAIN_FIGURES))
    p.add_argument("stats")
    p.add_argument("--title")
    p.add_argument("--out", required=True)
    p.set_defaults(func=_step(curtain_figure))
    p = add_parser("curtain-report", help="the self-contained Section 4 HTML report")
    p.add_argument("--preset", default="")
    p.add_argument("--stats", required=True)
    p.add_argument("--figures", nargs="+", default=[])
    p.add_argument("--kn", nargs="+", help="curtain statistics of the Fig. 9 k_n study")
    p.add_argument("--soft", help="soft-errors.csv of the Fig. 10 channel (soft-errors)")
    p.add_argument("--drain", help="RUN.drain.json of the draining hopper at Fig. 10's alpha (granval drain): its "
                                   "critical height beside the ladder's bed")
    p.add_argument("--resolved", help="resolved-n.csv of the softening study (resolved-n)")
    p.add_argument("--curtain-drain", help="RUN.drain.json of the curtain's hopper drained (scenes/curtain_drain.toml, "
                                           "granval drain): its critical height beside the curtain's bed")
    p.add_argument("--out", required=True)
    p.set_defaults(func=_step(curtain_report))
    p = add_parser("soft-stats", help="m-dot, <v>, beta just below the hopper exit of a run to JSON (Section 4.3)")
    p.add_argument("run")
    p.add_argument("--out", required=True)
    p.set_defaults(func=_step(soft_stats))
    p = add_parser("soft-errors", help="Fig. 10's table: percent errors against the reference, and each run's cost")
    p.add_argument("--reference", required=True, help="exit statistics JSON of the resolved reference run")
    p.add_argument("runs", nargs="+", help="exit statistics JSON of the N = 15 runs")
    p.add_argument("--out", required=True)
    p.set_defaults(func=_step(soft_errors))
    p = add_parser("softening-errors", help="softening-errors.csv: each softened preset's errors of the six "
                                            "quantities against k_n = 1e5 N/m, N = 50, intervals from replicas")
    p.add_argument("stats", nargs="+", help="statistics JSON of the runs and their references, every replica")
    p.add_argument("--price", action="append", metavar="TAG=PRESET", help="the preset whose k_n and N a tag runs")
    p.add_argument("--bench", help="optional granval bench CSV: the rates of the cost per simulated second")
    p.add_argument("--out", required=True)
    p.set_defaults(func=_step(softening_errors))
    p = add_parser("cheapest-within", help="the cheapest setting within 5 %% per case and friction model")
    p.add_argument("table", help="softening-errors.csv")
    p.add_argument("--limit", type=float, default=5.0, help="percent (default 5, the paper's standard)")
    p.add_argument("--out", required=True)
    p.set_defaults(func=_step(cheapest_within))
    p = add_parser("resolved-n", help="resolved-n.csv: the N at which each model's error falls below the Appendix A "
                                      "margins, per quantity and k_n")
    p.add_argument("table", help="softening-errors.csv")
    p.add_argument("--agreement", help="agreement.csv of the Appendix A runs (its margins; default: the fallback)")
    p.add_argument("--out", required=True)
    p.set_defaults(func=_step(resolved_n))
    p = add_parser("accuracy-cost-figure", help="error against cost per simulated second for one scene")
    p.add_argument("table", help="softening-errors.csv")
    p.add_argument("--case", required=True)
    p.add_argument("--out", required=True)
    p.set_defaults(func=_step(accuracy_cost_figure))
    p = add_parser("section43-figure", help="Fig. 9 (curtain statistics of the k_n study), Fig. 10 (soft-errors.csv), "
                                                "Fig. 11 (curtain statistics, then soft-errors.csv)")
    p.add_argument("kind", choices=["fig9", "fig10", "fig11"])
    p.add_argument("inputs", nargs="+")
    p.add_argument("--title")
    p.add_argument("--out", required=True)
    p.set_defaults(func=_step(section43_figure))


def main(argv=None) -> int:
    """The steps on their own (`python -m granval.reports.pipeline STEP ...`); the Makefile calls them as
    `granval STEP ...`, the same code."""
    parser = argparse.ArgumentParser(prog="python -m granval.reports.pipeline", description=__doc__)
    add_steps(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
