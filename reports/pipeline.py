"""The make pipeline's steps after the runs: `python -m granval.reports.pipeline stats|figure|agreement|report|pdf`.

Each step reads files and writes one file (renamed into place when complete), so make's timestamps decide what is
redone. Runs are named runs/<preset>/<case>.<tag>.h5 (reports/appendix_a.py).
"""
from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd

from granval.reports.appendix_a import LABELS, PAIRS, parse_name, sweep_label


def stats(args):
    from granval.comparison.runstats import run_statistics, write_statistics
    write_statistics(run_statistics(args.run, args.preset), args.out)
    print(f"wrote {args.out}")


def _load(paths):
    from granval.comparison.runstats import read_statistics
    return [(parse_name(p), read_statistics(p)) for p in paths]


def figure(args):
    import matplotlib.pyplot as plt

    from granval.comparison.figures import profile_figure, sweep_figure
    from granval.comparison.runstats import profile_of
    runs = _load(args.stats)
    partial = Path(args.out).with_name("partial-" + Path(args.out).name)   # keeps the .png suffix for savefig
    if args.kind == "matrix":
        profiles = {LABELS.get(tag, tag): profile_of(s) for (_, tag), s in runs}
        fig = profile_figure(profiles, experiment=args.experiment, out=partial, title=args.title, dodge=0.025)
    elif args.kind == "sweep":
        profiles = {sweep_label(tag, s["info"]): profile_of(s) for (_, tag), s in runs}
        fig = sweep_figure(profiles, experiment=args.experiment, out=partial, title=args.title)
    elif args.kind == "rose-tanaka":
        fig = rose_tanaka(runs, out=partial, title=args.title)
    else:
        fig = z_figure({tag: s for (_, tag), s in runs}, out=partial, title=args.title)
    plt.close(fig)
    os.replace(partial, args.out)
    print(f"wrote {args.out}")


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


def z_figure(by_tag: dict, *, out, title=None):
    """Per-bin z of each compared pair: one panel per pair, z against x/W per quantity, the limit shaded."""
    import matplotlib.pyplot as plt

    from granval.comparison.runstats import agreement_of
    pairs = [p for p in PAIRS if p.a in by_tag and p.b in by_tag]
    fig, axes = plt.subplots(1, len(pairs), figsize=(4.2 * len(pairs), 3.8), sharey=True, constrained_layout=True,
                             squeeze=False)
    styles = {"u_mean": ("tab:blue", "o", r"$\langle u \rangle$"), "v_mean": ("tab:red", "o", r"$\langle v \rangle$"),
              "u_std": ("tab:blue", "^", r"$u'$"), "v_std": ("tab:red", "^", r"$v'$"),
              "beta": ("0.3", "s", r"$\beta$")}
    for ax, pair in zip(axes[0], pairs):
        agreement = agreement_of(by_tag[pair.a], by_tag[pair.b], pair.thresholds)
        limit = pair.thresholds.mean_z_rms
        ax.axhspan(-limit, limit, color="0.92", zorder=0, label=f"|z| < {limit:g} (RMS limit)")
        for q, (colour, marker, label) in styles.items():
            ax.plot(agreement.z["x_over_W"], agreement.z[f"z_{q}"], marker, color=colour, mfc="none", ms=5,
                    label=f"{label}: RMS {agreement.z_rms[q]:.2f}")
        ax.axhline(0, color="0.6", lw=0.8)
        ax.set_title(f"{LABELS[pair.a]}\nvs {LABELS[pair.b]}", fontsize=9)
        ax.set_xlabel("x / W")
        ax.set_xlim(-1.05, 1.05)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.2), ncol=2, frameon=False)
    axes[0][0].set_ylabel("z = (a - b) / sqrt(ea^2 + eb^2)")
    if title:
        fig.suptitle(title)
    fig.savefig(out, dpi=130)
    return fig


def agreement_table(stats_by_run: list) -> pd.DataFrame:
    """One row per (case, pair): RMS z per quantity, the flow-rate ratio, the verdict against the pair's limits."""
    from granval.comparison.runstats import agreement_of
    by_case: dict[str, dict] = {}
    for (case, tag), s in stats_by_run:
        by_case.setdefault(case, {})[tag] = s
    rows = []
    for case, runs in by_case.items():
        for pair in PAIRS:
            if pair.a not in runs or pair.b not in runs:
                continue
            ag = agreement_of(runs[pair.a], runs[pair.b], pair.thresholds)
            ratio, err = ag.flow_ratio if ag.flow_ratio is not None else (np.nan, np.nan)
            failed = [q for q, ok in ag.passed.items() if not ok]
            rows.append(dict(case=case, a=pair.a, b=pair.b, question=pair.question,
                             **{f"z_rms_{q}": ag.z_rms[q] for q in ag.z_rms},
                             flow_ratio=ratio, flow_ratio_err=err,
                             limit_means=pair.thresholds.mean_z_rms, limit_flow=pair.thresholds.flow_ratio_z,
                             verdict="agree" if ag.all_passed else "DIFFER: " + ", ".join(failed)))
    return pd.DataFrame(rows)


def agreement(args):
    table = agreement_table(_load(args.stats))
    partial = Path(args.out).with_name(Path(args.out).name + ".partial")
    table.to_csv(partial, index=False, float_format="%.4g")
    os.replace(partial, args.out)
    print(f"wrote {args.out}")


def report(args):
    from granval.reports.html import write_report
    out = write_report(Path(args.out), preset=args.preset, stats=_load(args.stats), figures=args.figures,
                       agreement=pd.read_csv(args.agreement), bench=args.bench, experiment=args.experiment,
                       accuracy=args.accuracy)
    print(f"wrote {out}")


CHROMIUM_INSTALL = "apt-get install -y --no-install-recommends chromium poppler-utils"


def chromium() -> str:
    for name in ("chromium", "chromium-browser", "google-chrome"):
        if shutil.which(name):
            return shutil.which(name)
    raise SystemExit(f"granval: no headless Chromium to print the PDF with ({CHROMIUM_INSTALL}; make install-report-tools)")


def pdf(args):
    """The HTML printed by headless Chromium: the same page, paginated (A4, the report's print styles)."""
    html, out = Path(args.html).resolve(), Path(args.out)
    partial = out.with_name("partial-" + out.name)
    with tempfile.TemporaryDirectory() as profile:   # a private profile: two prints may run at once (make -j2)
        subprocess.run([chromium(), "--headless", "--no-sandbox", "--disable-gpu", "--no-pdf-header-footer",
                        f"--user-data-dir={profile}", f"--print-to-pdf={partial}", html.as_uri()],
                       check=True, capture_output=True, timeout=300)
    os.replace(partial, out)
    print(f"wrote {out}")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m granval.reports.pipeline", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("stats", help="a run's profile, flow rate and facts to JSON")
    p.add_argument("run")
    p.add_argument("--preset", default="")
    p.add_argument("--out", required=True)
    p.set_defaults(func=stats)
    p = sub.add_parser("figure", help="Fig. 13/14 (matrix), Fig. 12 (sweep), per-bin z (z) or Fig. 2 (rose-tanaka)")
    p.add_argument("kind", choices=["matrix", "sweep", "z", "rose-tanaka"])
    p.add_argument("stats", nargs="+")
    p.add_argument("--experiment", help="digitized Natarajan et al. (1995) points (comparison/figures.py)")
    p.add_argument("--title")
    p.add_argument("--out", required=True)
    p.set_defaults(func=figure)
    p = sub.add_parser("agreement", help="the agreement table of the compared pairs to CSV")
    p.add_argument("stats", nargs="+")
    p.add_argument("--out", required=True)
    p.set_defaults(func=agreement)
    p = sub.add_parser("report", help="the self-contained HTML report")
    p.add_argument("--preset", default="")
    p.add_argument("--stats", nargs="+", required=True)
    p.add_argument("--figures", nargs="+", default=[])
    p.add_argument("--agreement", required=True)
    p.add_argument("--bench", help="optional CSV: scene, engine, workers, particles, steps, wall_s, "
                                   "particle_steps_per_s")
    p.add_argument("--experiment")
    p.add_argument("--accuracy", help="optional accuracy.csv of granval accuracy (its .png beside it)")
    p.add_argument("--out", required=True)
    p.set_defaults(func=report)
    p = sub.add_parser("pdf", help="print the HTML report to PDF with headless Chromium")
    p.add_argument("html")
    p.add_argument("--out", required=True)
    p.set_defaults(func=pdf)
    args = parser.parse_args(argv)
    try:
        args.func(args)
    except (OSError, ValueError) as err:   # an unreadable run, statistics file or CSV: its name and why, one line
        print(f"granval: error: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
