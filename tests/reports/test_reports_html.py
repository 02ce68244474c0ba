"""The Appendix A report from the ci runs: one self-contained HTML file and its PDF, with the agreement table."""
import os
import re
import shutil
import subprocess

import pandas as pd
import pytest

from appendix_ci import appendix_ci, stats_names  # noqa: F401  (the session fixture)
from granval.reports.pipeline import CHROMIUM_INSTALL, main
from granval.reports.html import short_pair

NUMBA = ("numba-static", "numba-history")


def tool(name):
    """chromium and pdftoppm must be there in CI (make install-report-tools); locally a missing one skips."""
    if shutil.which(name) is None:
        if os.environ.get("CI"):
            pytest.fail(f"CI is set but `{name}` is not on PATH; install it with `{CHROMIUM_INSTALL}`")
        pytest.skip(f"`{name}` is not installed ({CHROMIUM_INSTALL})")


@pytest.fixture(scope="module")
def report(appendix_ci, tmp_path_factory):
    """The report of the Numba friction-model runs of both channels (no LIGGGHTS needed), with a bench CSV."""
    names = stats_names("channel_smooth", NUMBA) + stats_names("channel_rough", NUMBA)
    folder = appendix_ci(*names, "figures/fig13-channel_smooth.png")
    out = tmp_path_factory.mktemp("report")
    stats = [str(folder / n) for n in names]
    assert main(["agreement", *stats, "--out", str(out / "agreement.csv")]) == 0
    verdicts = out / "verdicts-channel_smooth.png"
    assert main(["figure", "verdicts", str(out / "agreement.csv"), "--case", "channel_smooth",
                 "--out", str(verdicts)]) == 0
    bench = out / "bench.csv"
    bench.write_text("scene,engine,workers,particles,steps,wall_s,particle_steps_per_s\n"
                     "channel-static,numba,1,1500,1000,10.0,150000\n"
                     "channel-static,numba,2,1500,1000,6.0,250000\n"
                     "channel-static,liggghts,1,1500,1000,20.0,75000\n")
    accuracy = out / "accuracy.csv"   # as granval accuracy writes it (two cases of the sweep)
    accuracy.write_text("case,k_n,N,integrator,tangential,wall_s,cpu_s,e_error,flow_error,v_exit_error,"
                        "beta_exit_error,reference_flow_uncertainty\n"
                        "a,100000.0,15,verlet,static,9.0,8.0,0.001,0.03,0.01,0.02,0.04\n"
                        "b,100000.0,50,verlet,static,26.0,24.0,0.0001,0.0,0.0,0.0,0.04\n")
    claims = out / "claims.csv"
    assert main(["claims", *stats, "--agreement", str(out / "agreement.csv"), "--bench", str(bench),
                 "--out", str(claims)]) == 0
    html = out / "appendix-a-ci.html"
    assert main(["report", "--preset", "ci", "--stats", *stats, "--figures",
                 str(folder / "figures/fig13-channel_smooth.png"), str(verdicts),
                 "--agreement", str(out / "agreement.csv"), "--claims", str(claims), "--bench", str(bench),
                 "--accuracy", str(accuracy), "--out", str(html)]) == 0
    return html, pd.read_csv(out / "agreement.csv")


def test_html_is_self_contained_with_figures_and_the_agreement_table(report):
    html, table = report
    text = html.read_text()
    assert len(re.findall(r'src="data:image/png;base64,', text)) == 2
    assert not re.search(r'(src|href)="(https?:|file:|/)', text), "the report must open offline, on its own"
    assert set(table["case"]) == {"channel_smooth", "channel_rough"}
    model = table[table["kind"] == "model"]
    assert len(model) == 2 * 6                        # static vs history, six quantities, per channel
    assert set(table["kind"]) == {"model", "replica"}
    for pair in set(model["pair"]):
        assert short_pair(pair) in text                # the report's short names (N static vs N full)
    assert "Does the static friction model change channel-flow statistics?" in text
    assert "What the paper reports" in text and "roughly equivalent" in text
    # no sweep among these runs: the margins say they are the fallback, and the claims table comes first
    assert "<b>the fallback</b> (no sensitivity sweep among these runs)" in text
    assert text.index("rule (fixed before the runs)") < text.index("The paper's parameters and these runs'")
    assert "N static vs N full" in text and "1e5 (Table 1)" in text
    # the bench as rates per engine and worker count with their ratios: 0.15 / 0.075 = 2.00, 0.25 / 0.15 = 1.67
    assert "Benchmark" in text and "0.15" in text and "2.00" in text and "1.67" in text
    assert "run (s)" in text and "compile (s)" in text                           # warm run times, compile apart
    assert "history / static" in text and "warm run times" in text
    assert "fastest particle at opening (m/s)" in text                          # each bed, at rest (ci)
    assert "Started from a bed NOT at rest" not in text
    assert "How much faster is N = 15 than N = 50" in text and "<td>3.00</td>" in text   # 24 s / 8 s of CPU


def test_pdf_has_the_same_content(report, tmp_path):
    tool("chromium")
    tool("pdftoppm")
    html, _ = report
    pdf = tmp_path / "appendix-a-ci.pdf"
    assert main(["pdf", str(html), "--out", str(pdf)]) == 0
    assert pdf.read_bytes().startswith(b"%PDF")
    subprocess.run(["pdftoppm", "-png", "-r", "40", str(pdf), str(tmp_path / "page")], check=True, timeout=120)
    pages = sorted(tmp_path.glob("page*.png"))
    assert len(pages) >= 2, "the report (text, tables and figures) spans several A4 pages"
    if shutil.which("pdftotext"):
        text = subprocess.run(["pdftotext", str(pdf), "-"], capture_output=True, text=True, check=True).stdout
        assert "every verdict" in text and "What the paper reports" in text


def test_false_alarms_are_counted_per_case_and_a_case_beyond_the_bound_is_named():
    """Replica pairs of one case have no real difference: a case whose replicas come out `different` more often
    than the familywise 10 %, or whose intervals cover zero clearly less often than 90 %, has noise its intervals
    miss; the report names it, with the rate's Clopper-Pearson interval, and reads its verdicts as provisional."""
    from granval.reports.html import _false_alarms
    rows = [dict(kind="replica", case="calm", verdict="different" if k < 1 else "equivalent", bins=10,
                 zero_coverage=0.9, nonzero=False) for k in range(12)]
    rows += [dict(kind="replica", case="rough", verdict="different" if k < 3 else "inconclusive", bins=10,
                  zero_coverage=0.9, nonzero=k < 3) for k in range(12)]
    rows += [dict(kind="model", case="rough", verdict="different", bins=10, zero_coverage=0.0, nonzero=True)]
    text = _false_alarms(pd.DataFrame(rows))
    assert "24 replica-pair rows" in text and "4 different" in text and "16.7 %" in text
    assert "1 of 12 (8 %)" in text and "3 of 12 (25 %)" in text
    assert "Beyond the bound: rough." in text and "provisional" in text
    calm_only = _false_alarms(pd.DataFrame([r for r in rows if r["case"] == "calm"]))
    assert "Beyond the bound" not in calm_only and ">met<" in calm_only
    blind = [dict(r, verdict="equivalent", zero_coverage=0.5) for r in rows if r["case"] == "calm"]
    assert "Beyond the bound: calm." in _false_alarms(pd.DataFrame(blind))     # no false alarm, but 50 % coverage


def test_the_claims_table_comes_first_with_units_short_names_and_provisional_marks():
    from granval.reports.html import _claims, _claims_answer, short_pair
    claims = pd.DataFrame([
        dict(claim="C1", statement="mu has the most pronounced effect on <v>", pair="mu0 vs base", quantity="v_mean",
             rule="rule one", measured=-0.0123, ci_low=-0.0130, ci_high=-0.0116, verdict="supported",
             provisional=False),
        dict(claim="C4", statement="v' larger with the full model", pair="numba-static vs liggghts-history",
             quantity="v_fluct", rule="rule four", measured=-0.0004, ci_low=-0.0009, ci_high=0.0001,
             verdict="inconclusive", provisional=True),
        dict(claim="C4", statement="v' larger with the full model", pair="numba-static vs numba-history",
             quantity="v_fluct", rule="rule four", measured=-0.0003, ci_low=-0.0008, ci_high=0.0002,
             verdict="inconclusive", provisional=True),
        dict(claim="C6", statement="the full model costs more", pair="numba-history vs numba-static",
             quantity="time per particle-step", rule="rule six", measured=1.5, ci_low=float("nan"),
             ci_high=float("nan"), verdict="supported", provisional=False)])
    html = _claims(claims)
    assert "-12.30 [-13.00, -11.60] mm/s" in html and "1.50&times;" in html
    assert "N static vs L full" in html and "N static vs N full" in html
    assert html.count("rule four") == 1 and html.count("<b>provisional</b>") == 2   # a claim's rule once
    assert "4 claim tests: 2 supported, 0 contradicted, 2 inconclusive; 2 provisional" in _claims_answer(claims)
    assert short_pair("numba-static r1 vs r2") == "N static r1 vs r2" and short_pair("mu0 vs base") == "mu0 vs base"


def test_the_bench_reads_as_rates_and_ratios_and_gives_the_models_cost():
    """granval bench's CSV in the report: per scene both engines' rates (M particle-steps/s) and the ratios, the
    start-up rows beneath, and the history model's cost against static from the idle rates (not the runs' times)."""
    from granval.reports.html import _bench, _model_cost
    rows = [("bed-static", "numba", 1, 6.0e6), ("bed-static", "numba", 2, 10.8e6), ("bed-static", "liggghts", 1, 5.0e6),
            ("bed-history", "numba", 1, 4.0e6), ("bed-history", "liggghts", 1, 4.0e6),
            ("profile:bed-static:pairs", "numba", 1, 1.0), ("compile-cold", "numba", 2, 1.0)]
    table = pd.DataFrame([dict(scene=s, engine=e, workers=w, particles=10000, steps=2000,
                               wall_s=23.5 if s == "compile-cold" else 1.0, particle_steps_per_s=r)
                          for s, e, w, r in rows])
    html = _bench(table)
    assert "10,000" in html and "6.00" in html and "1.20" in html and "1.80" in html  # 6/5 and 10.8/6
    assert "profile:" not in html and "compile-cold: 23.5 s" in html
    cost = _model_cost(table)
    assert "Numba 1.50 (bed at rest)" in cost and "LIGGGHTS 1.25 (bed at rest)" in cost
    assert _model_cost(table[table["scene"] != "bed-history"]) == ""
    odd = _bench(pd.DataFrame(dict(scene=["x"], rate=[1.0])))  # not granval bench's columns: shown as it is
    assert "<table>" in odd and "rate" in odd


def test_the_bench_shows_lammps_beside_liggghts_and_the_faster_peer():
    """A bench with LAMMPS rows (granval bench: `lammps` on 1 process, `lammps-omp` of 2 threads) gets their
    columns and Numba over the faster peer; a bench without them keeps the two-engine table."""
    from granval.reports.html import _bench
    rows = [("channel-history", "numba", 1, 6.0e6), ("channel-history", "liggghts", 1, 2.0e6),
            ("channel-history", "lammps", 1, 3.0e6), ("channel-history", "lammps-omp", 2, 5.0e6)]
    table = pd.DataFrame([dict(scene=s, engine=e, workers=w, particles=1000, steps=100, wall_s=1.0,
                               particle_steps_per_s=r) for s, e, w, r in rows])
    html = _bench(table)
    assert "LAMMPS 1" in html and "LAMMPS omp 2" in html and "faster peer" in html
    assert "3.00" in html and "2.00" in html     # Numba over LIGGGHTS (6/2) and over the faster peer, LAMMPS (6/3)
    plain = _bench(table[~table["engine"].str.startswith("lammps")])
    assert "LAMMPS" not in plain and "3.00" in plain


HELD_OUT_TAGS = '''
[[appendix_a.cases]]
scene = "channel_smooth"
angle = 65.5
label = "held-out case"
tags = ["numba-none", "liggghts-none-mu0.2", "numba-static-lammpslaw-kn8"]
'''


def test_a_held_out_tag_in_the_matrix_file_alone_gets_a_short_name_and_a_regime_row(tmp_path):
    """The report's short names and its regime table read the matrix's tag grammar, not a list of tags: a case
    whose models only a copy of the matrix file names gets both."""
    import numpy as np

    from granval import matrix
    from granval.reports.html import _regime, short_tag
    held = tmp_path / "matrix.toml"
    held.write_text(matrix.MATRIX_FILE.read_text() + HELD_OUT_TAGS)
    m = matrix.load(held)
    tags = sorted({t for c in m.cases for t in c.all_tags()})
    assert {"numba-none", "liggghts-none-mu0.2", "numba-static-lammpslaw-kn8"} <= set(tags)
    assert len({short_tag(t) for t in tags}) == len(tags)                  # one short name per tag
    assert [short_tag(t) for t in ("numba-none", "liggghts-none-mu0.2", "numba-static-lammpslaw-kn8")] == \
        ["N none", "L none mu0.2", "N static (LM law) kn8"]
    assert short_tag("numba-history-liggghtslaw") == "N full (L law)" and short_tag("mu0 vs base") == "mu0 vs base"

    x = np.linspace(-0.9, 0.9, 7)
    def estimate(value):
        return dict(value=list(np.full_like(x, value)), se=list(np.full_like(x, 1e-4)), dof=list(np.full_like(x, 50)))
    def stats(replica):   # a plug of dense beads, its window above the plates: the paper's channel flow
        return dict(estimates=dict(x_over_W=list(x), u_mean=estimate(1e-4), v_mean=estimate(-0.3 - 1e-3 * replica),
                                   u_fluct=estimate(0.01), v_fluct=estimate(0.02), beta=estimate(0.58)),
                    statistics=dict(y_window=[0.1, 0.2]), info=dict(hopper_top=0.05))
    case = m.cases[-1].case.name
    html = _regime([((case, k, t), stats(k)) for k in (1, 2, 3) for t in m.cases[-1].tags])
    rows = re.findall(r"<tr>.*?</tr>", html, re.S)[1:]
    assert len(rows) == 1 and case in rows[0] and "numba-none" in rows[0] and ">channel flow<" in rows[0]
