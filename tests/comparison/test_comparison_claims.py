"""Appendix A's claims as tests (comparison/claims.py), the margins from the sensitivity sweep
(comparison/margins.py) and the calibration (comparison/calibration.py), on synthetic statistics with known
answers: no engine runs."""
import numpy as np
import pandas as pd
import pytest

from granval.comparison.calibration import calibration, clopper_pearson, failing_cases
from granval.comparison.claims import COLUMNS
from granval.comparison.equivalence import MARGINS, Estimate, judge, verdict_of
from granval.comparison.margins import sensitivity_margins, slope
from granval.reports.pipeline import agreement_table, claims_table
from fake_stats import BINS, X, fake_run

def sweep_runs(rng, replicas=3, **kw):
    out = []
    for k in range(1, replicas + 1):
        for tag, mu, e in (("numba-static", 0.092, 0.97), ("numba-static-mu0", 0.0, 0.97),
                           ("numba-static-mu0.05", 0.05, 0.97), ("numba-static-mu0.15", 0.15, 0.97),
                           ("numba-static-e0.9", 0.092, 0.9), ("numba-static-e0.95", 0.092, 0.95),
                           ("numba-static-e1", 0.092, 1.0)):
            out.append((("channel_rough-a49.4", k, tag), fake_run(rng, mu=mu, e=e, **kw)))
    return out


def matrix_runs(rng, case, replicas=3, history_vf=0.0, **kw):
    out = []
    for k in range(1, replicas + 1):
        for tag in ("numba-static", "numba-history", "liggghts-static", "liggghts-history"):
            out.append(((case, k, tag), fake_run(rng, vf_shift=history_vf if "history" in tag else 0.0, **kw)))
    return out


@pytest.fixture(scope="module")
def pipeline():
    rng = np.random.default_rng(2)
    runs = sweep_runs(rng, noise=0.0001) + matrix_runs(rng, "channel_smooth", history_vf=0.0006) + \
        matrix_runs(rng, "channel_rough")
    table = agreement_table(runs)
    return runs, table, claims_table(runs, table)


def test_margins_come_from_the_sweep_and_fall_back_explicitly():
    rng = np.random.default_rng(4)
    by_tag = {}
    for (_, _, tag), s in sweep_runs(rng):
        by_tag.setdefault(tag, []).append(s)
    margins = sensitivity_margins(by_tag, case="channel_rough-a49.4")
    # <v>: 0.3 m/s per unit mu, times u_mu = 0.006: 1.8 mm/s of a 94 mm/s plug (1.9 %); e moves nothing
    assert margins["v_mean"].origin == "sensitivity"
    assert margins["v_mean"].fraction == pytest.approx(0.3 * 0.006 / np.mean(0.094 * (1 - 0.1 * X ** 2)), rel=0.15)
    assert margins["v_mean"].se < 0.3 * margins["v_mean"].fraction
    assert margins["u_mean"].fraction < 0.3 * margins["u_mean"].se + 1e-3   # no sensitivity: margin ~ its noise
    fallback = sensitivity_margins(None)
    assert fallback == MARGINS and all(m.origin == "fallback" and "fallback" in m.source for m in fallback.values())


def test_slope_recovers_a_line_and_widens_on_scatter():
    b, se = slope([0.0, 1.0, 2.0], np.array([1.0, 3.0, 5.0]), np.array([0.1, 0.1, 0.1]))
    assert b == pytest.approx(2.0) and se == pytest.approx(0.1 / np.sqrt(2))
    _, wide = slope([0.0, 1.0, 2.0], np.array([1.0, 4.0, 5.0]), np.array([0.1, 0.1, 0.1]))
    assert wide > 3 * se


def test_no_friction_is_beyond_the_margin_and_c1_is_supported(pipeline):
    _, table, claims = pipeline
    row = table[(table["pair"] == "mu0 vs base") & (table["quantity"] == "v_mean")].iloc[0]
    assert row["verdict"] == "different" and row["difference"] < 0 and str(row["nonzero"]) == "True"
    assert row["ci_high"] < -row["margin_high"]                 # the printed interval is the one that decided
    c1 = claims[(claims["claim"] == "C1") & (claims["pair"] == "mu0 vs base")].iloc[0]
    assert c1["verdict"] == "supported" and not c1["provisional"]
    c2 = claims[(claims["claim"] == "C2") & (claims["pair"] == "mu0 vs base")].iloc[0]
    assert c2["verdict"] == "supported" and c2["measured"] > 0
    c3 = claims[claims["claim"] == "C3"]
    assert set(c3["verdict"]) == {"supported"}                 # e does nothing here


def test_claims_csv_has_the_fixed_columns_and_judges_the_papers_pair(pipeline):
    _, table, claims = pipeline
    assert list(claims.columns) == COLUMNS
    assert set(claims["claim"]) == {"C1", "C2", "C3", "C4", "C5", "C6"}
    assert set(claims["verdict"]) <= {"supported", "contradicted", "inconclusive"}
    assert "numba-static vs liggghts-history" in set(table.loc[table["kind"] == "model", "pair"])
    for pair in ("numba-static vs liggghts-history", "numba-static vs numba-history",
                 "liggghts-static vs liggghts-history"):
        assert {"C4", "C5", "C6"} <= set(claims.loc[claims["pair"] == pair, "claim"])
    # smooth: v' 0.6 mm/s larger with the full model, about ten margins: C4 supported on every model pair
    c4 = claims[claims["claim"] == "C4"]
    assert set(c4["verdict"]) == {"supported"} and (c4["measured"] < 0).all()
    # the rough channel's walls show no difference here: C5 is never supported
    assert "supported" not in set(claims.loc[claims["claim"] == "C5", "verdict"])
    assert "contradicted" in set(claims.loc[claims["claim"] == "C5", "verdict"])
    cost = claims[(claims["claim"] == "C6") & claims["quantity"].str.startswith(("time", "memory"))]
    assert len(cost) == 4 and set(cost["verdict"]) == {"inconclusive"}     # no bench CSV given


def test_c6_cost_reads_the_bench():
    rng = np.random.default_rng(8)
    runs = matrix_runs(rng, "channel_smooth") + matrix_runs(rng, "channel_rough")
    table = agreement_table(runs)
    # the bench's memory rows (studies/bench.memory_rows): bytes_per_particle measured per engine and model
    bench = pd.DataFrame([dict(scene=s, engine=e, workers=1, particle_steps_per_s=r, bytes_per_particle=m)
                          for s, e, r, m in (("channel-static", "numba", 6e6, None),
                                             ("channel-history", "numba", 4e6, None),
                                             ("channel-static", "liggghts", 5e6, None),
                                             ("channel-history", "liggghts", 5e6, None),
                                             ("memory-static", "numba", 1e6, 200),
                                             ("memory-history", "numba", 1e6, 300),
                                             ("memory-static", "liggghts", 1e6, 500),
                                             ("memory-history", "liggghts", 1e6, 500))])
    claims = claims_table(runs, table, bench)
    claims["quantity"] = claims["quantity"].str.split(" \\(").str[0]
    cost = claims[claims["quantity"].isin(["time per particle-step", "memory per particle"])].set_index(
        ["pair", "quantity"])
    assert cost.loc[("numba-history vs numba-static", "time per particle-step"), "measured"] == pytest.approx(1.5)
    assert cost.loc[("numba-history vs numba-static", "time per particle-step"), "verdict"] == "supported"
    assert cost.loc[("numba-history vs numba-static", "memory per particle"), "measured"] == pytest.approx(1.5)
    assert cost.loc[("numba-history vs numba-static", "memory per particle"), "verdict"] == "supported"
    assert cost.loc[("liggghts-history vs liggghts-static", "memory per particle"), "verdict"] == "inconclusive"
    assert cost.loc[("liggghts-history vs liggghts-static", "time per particle-step"), "verdict"] == "inconclusive"
    assert "C1" not in set(claims["claim"])                     # no sweep among the runs: no sweep claims


def test_an_interval_inside_the_margin_is_never_different_and_straddling_is_inconclusive():
    rng = np.random.default_rng(1)
    for _ in range(2000):
        m = rng.uniform(0.1, 2.0)
        lo = rng.uniform(-3, 3)
        hi = lo + rng.uniform(0, 3)
        v = verdict_of(lo, hi, m)
        if -m <= lo and hi <= m:
            assert v == "equivalent"
        elif lo > m or hi < -m:
            assert v == "different"
        else:
            assert v == "inconclusive"
    assert verdict_of(0.2, 0.9, 1.0) == "equivalent"            # nonzero but negligible
    assert verdict_of(0.5, 1.5, 1.0) == "inconclusive"           # excludes 0, straddles the margin
    # a profile: the reported interval of a `different` row lies beyond the margin at the family level
    a = Estimate(np.full(BINS, 0.2), np.full(BINS, 0.01), np.full(BINS, 30.0))
    b = Estimate(np.zeros(BINS), np.full(BINS, 0.01), np.full(BINS, 30.0))
    j = judge("v_fluct", a, b, X, margin=0.1)
    assert j.verdict == "different" and j.ci_low > 0.1 and j.level > 0.99 and j.nonzero
    j = judge("v_fluct", a, b, X, margin=0.2)                      # the difference sits on the margin
    assert j.verdict == "inconclusive" and j.ci_low < 0.2 < j.ci_high


def test_a_margin_with_its_own_error_counts_against_both_verdicts():
    a, b = Estimate(0.125, 0.001, 100.0), Estimate(0.0, 0.001, 100.0)
    assert judge("mass_flow_rate", a, b, margin=0.1).verdict == "different"
    assert judge("mass_flow_rate", a, b, margin=0.1, margin_se=0.02).verdict == "inconclusive"
    near = Estimate(0.09, 0.001, 100.0)
    assert judge("mass_flow_rate", near, b, margin=0.1).verdict == "equivalent"
    assert judge("mass_flow_rate", near, b, margin=0.1, margin_se=0.02).verdict == "inconclusive"


def test_clopper_pearson():
    lo, hi = clopper_pearson(0, 10)
    assert lo == 0.0 and hi == pytest.approx(1 - 0.05 ** 0.1)
    lo, hi = clopper_pearson(5, 10)
    assert lo == pytest.approx(1 - hi)


def test_replica_pairs_with_inflated_false_alarms_make_the_case_provisional(pipeline):
    runs, table, _ = pipeline
    cal = calibration(table).set_index("case")
    assert cal["met"].all(), cal
    assert (cal["coverage"] > 0.8).all()
    bad = table.copy()
    rough = (bad["kind"] == "replica") & (bad["case"] == "channel_rough")
    bad.loc[bad.index[rough][: int(0.3 * rough.sum())], "verdict"] = "different"
    assert failing_cases(bad) == {"channel_rough"}
    claims = claims_table(runs, bad)
    assert claims.loc[claims["claim"].isin(["C5", "C6"]) & ~claims["quantity"].str.startswith(("time", "memory")),
                      "provisional"].all()
    assert not claims.loc[claims["claim"].isin(["C1", "C4"]), "provisional"].any()


def test_replica_pairs_use_the_pooled_estimators_bed_to_bed_noise():
    """Beds that differ beyond their within-run errors: a replica pair judged on within-run noise alone would be
    nonzero nearly always; with the pooled estimator's per-replica bed-to-bed variance its intervals cover 0."""
    rng = np.random.default_rng(6)
    runs = []
    for k in range(1, 4):
        runs.append((("beds", k, "numba-static"), fake_run(rng, replica_shift=0.004 * rng.normal(), noise=0.0002)))
    table = agreement_table(runs)
    rows = table[(table["kind"] == "replica") & (table["quantity"] == "v_mean")]
    assert (rows["zero_coverage"] > 0.5).all(), rows


def test_a_margin_the_budget_cannot_resolve_is_named_not_counted(pipeline):
    """<u> is zero by symmetry and moved by neither coefficient: its margin is about its own noise, below the
    typical half-width, so it is named unresolvable and no claim counts it; <v>'s margin is resolved."""
    from granval.comparison.margins import resolution
    _, table, claims = pipeline
    res = resolution(table).set_index(["case", "quantity"])
    for case in ("channel_smooth", "channel_rough", "channel_rough-a49.4"):
        assert not res.loc[(case, "u_mean"), "resolvable"]
        assert res.loc[(case, "u_mean"), "why"] == "the budget cannot resolve the margin"
        assert res.loc[(case, "v_mean"), "resolvable"]
        assert res.loc[(case, "v_mean"), "half_width"] < res.loc[(case, "v_mean"), "margin"]
    assert set(table.loc[table["quantity"] == "u_mean", "resolvable"]) == {False}
    assert not claims["quantity"].str.contains("u_mean").any()


def test_c6_memory_without_a_bench_column_is_numbas_own_estimate_and_liggghts_not_measured():
    from granval.limits import bytes_per_particle
    rng = np.random.default_rng(9)
    runs = matrix_runs(rng, "channel_smooth") + matrix_runs(rng, "channel_rough")
    per = {history: bytes_per_particle(rotation=True, history=history, walls=6, skin=0.2) for history in (False, True)}
    for (_, _, tag), s in runs:
        if tag.startswith("numba-"):
            s["info"]["numba_bytes_per_particle"] = per[tag == "numba-history"]
    assert per[True] > 1.05 * per[False]          # the springs (and their copies) in every list entry
    table = agreement_table(runs)
    bench = pd.DataFrame([dict(scene=s, engine="numba", workers=1, particle_steps_per_s=r)      # rates, no memory
                          for s, r in (("channel-static", 6e6), ("channel-history", 4e6))])
    claims = claims_table(runs, table, bench)
    memory = claims[(claims["claim"] == "C6") & claims["quantity"].str.startswith("memory")].set_index("pair")
    numba = memory.loc["numba-history vs numba-static"]
    assert numba["measured"] == pytest.approx(per[True] / per[False])
    assert numba["verdict"] == "supported" and "Numba's estimate, channel_smooth" in numba["quantity"]
    ligg = memory.loc["liggghts-history vs liggghts-static"]
    assert np.isnan(ligg["measured"]) and ligg["verdict"] == "inconclusive" and "not measured" in ligg["quantity"]


def test_c6_memory_reads_each_engines_measured_bytes_per_particle():
    """The bench's memory rows (peak resident memory's growth per particle, studies/bench.memory_rows) judge
    C6-memory for every engine the bench measured, LAMMPS included; the Numba engine's estimate stands beside its
    measurement; a slope at or below zero is no size's cost and judges nothing."""
    rng = np.random.default_rng(10)
    runs = matrix_runs(rng, "channel_smooth") + matrix_runs(rng, "channel_rough")
    for (_, _, tag), s in runs:
        if tag.startswith("numba-"):
            s["info"]["numba_bytes_per_particle"] = 3921.0 if tag == "numba-history" else 1607.0
    table = agreement_table(runs)
    measured = {("numba", "static"): 1012, ("numba", "history"): 1881, ("liggghts", "static"): 888,
                ("liggghts", "history"): 1231, ("lammps", "static"): 854, ("lammps", "history"): 1455}
    rows = [dict(scene=f"memory-{model}", engine=engine, workers=1, particles=100000, steps=50, wall_s=1.0,
                 particle_steps_per_s=5e6, repeats=1, note="", bytes_per_particle=b)
            for (engine, model), b in measured.items()]
    memory = claims_table(runs, table, pd.DataFrame(rows))
    memory = memory[(memory["claim"] == "C6") & memory["quantity"].str.startswith("memory")].set_index("pair")
    assert set(memory.index) == {f"{e}-history vs {e}-static" for e in ("numba", "liggghts", "lammps")}
    for engine in ("numba", "liggghts", "lammps"):
        row = memory.loc[f"{engine}-history vs {engine}-static"]
        assert row["measured"] == pytest.approx(measured[engine, "history"] / measured[engine, "static"])
        assert row["verdict"] == "supported" and "measured: peak resident memory" in row["quantity"]
    assert "granval/limits.py computes 3921 against 1607 B" in memory.loc["numba-history vs numba-static", "quantity"]
    # a noisy slope at or below zero: nothing judged
    rows[2]["bytes_per_particle"] = -40.0
    memory = claims_table(runs, table, pd.DataFrame(rows))
    ligg = memory[(memory["pair"] == "liggghts-history vs liggghts-static")
                  & memory["quantity"].str.startswith("memory")].iloc[0]
    assert np.isnan(ligg["measured"]) and ligg["verdict"] == "inconclusive" and "at or below zero" in ligg["quantity"]
