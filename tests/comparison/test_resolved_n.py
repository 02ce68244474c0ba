"""resolved-n.csv (issue 39): the smallest N from which on each model's error interval lies inside the Appendix A
margin, per quantity and k_n, or "not reached"; from synthetic softening-errors and agreement tables."""
import math

import pandas as pd
import pytest

from granval.comparison.resolved import NOT_REACHED, RESOLVED_COLUMNS, margin_percents, resolved_n
from granval.comparison.soft import SOFTENING_COLUMNS


def row(tangential, k_n, n, quantity, error, lo, hi, role="ladder", case="channel_smooth", engine="numba",
        integrator="verlet", tag=None):
    return dict(preset="", tangential=tangential, normal_stiffness=k_n, steps_per_collision=n, quantity=quantity,
                error_percent=error, ci_low=lo, ci_high=hi, case=case, engine=engine, integrator=integrator,
                role=role, tag=tag or f"{engine}-{tangential}-kn{k_n:g}-N{n:g}", reference="", replicas=2,
                reference_replicas=2, level=0.9, workers=1, particles=1000, particle_steps_per_simulated_s=1e9,
                wall_s_per_simulated_s=100.0, cost_h_per_simulated_s=0.1)


ROWS = [
    row("static", 1e5, 50, "beta", 0.0, -0.4, 0.4, role="reference"),       # never a candidate
    # static at 2e3: N = 20 outside a 3.09 % margin, N = 50 inside -> N = 50
    row("static", 2e3, 20, "beta", 8.0, 6.0, 10.0, role="preset"),
    row("static", 2e3, 50, "beta", 1.0, -0.5, 2.5),
    # history at 2e3: inside from N = 20 on
    row("history", 2e3, 20, "beta", 1.0, 0.2, 1.8, role="preset"),
    row("history", 2e3, 50, "beta", 0.5, -0.3, 1.3),
    # static at 1e4: a lucky N = 15 inside, but N = 30 outside: not reached, the error shown at N = 30
    row("static", 1e4, 15, "beta", 0.1, -1.0, 1.2),
    row("static", 1e4, 30, "beta", 5.0, 3.0, 7.0),
    # an interval straddling the margin is not inside (the equivalence rule: wholly inside)
    row("history", 1e4, 15, "beta", 2.5, 1.0, 3.2),
    # m-dot of the static model at 2e3 against a margin from another agreement row
    row("static", 2e3, 20, "mass_flow_rate", 0.3, -0.4, 1.0, role="preset"),
    # an RK2 point is its own model; a nan interval is never inside
    row("static", 2e3, 20, "beta", 1.0, 0.5, 1.5, integrator="rk2", tag="numba-static-rk2"),
    row("static", 2e3, 50, "beta", 0.2, math.nan, math.nan, integrator="rk2", tag="numba-static-kn2e3-N50-rk2"),
]
AGREEMENT = [dict(case="channel_smooth", quantity="beta", margin=0.018, margin_origin="sensitivity",
                  margin_fraction=f) for f in (0.0309, 0.0309, 0.0311)] + [
    dict(case="channel_smooth", quantity="mass_flow_rate", margin=0.008, margin_origin="sensitivity",
         margin_fraction=0.008)]


def by(rows, **keys):
    found = [r for r in rows if all(r[k] == v for k, v in keys.items())]
    assert len(found) == 1, (keys, found)
    return found[0]


def test_margins_are_the_agreement_fractions_in_percent_with_the_fallback_elsewhere():
    m = margin_percents(AGREEMENT)
    assert m[("channel_smooth", "beta")] == (pytest.approx(3.09), "sensitivity")        # the median fraction
    assert m[("channel_smooth", "mass_flow_rate")][0] == pytest.approx(0.8)
    assert m[("", "v_fluct")] == (pytest.approx(5.0), "fallback (no agreement.csv margin)")
    assert margin_percents(None)[("", "beta")][0] == pytest.approx(5.0)
    with pytest.raises(ValueError, match="margin_fraction"):
        margin_percents([dict(case="c", quantity="beta", margin=0.01)])


def test_the_smallest_n_from_which_on_every_interval_is_inside_the_margin():
    out = resolved_n(ROWS, margin_percents(AGREEMENT))
    assert all(r["normal_stiffness"] != 1e5 for r in out)        # the reference is what the others are judged by
    s = by(out, model="static", quantity="beta", normal_stiffness=2e3)
    assert (s["steps_per_collision"], s["within"], s["error"], s["margin"]) == (50.0, "yes", 1.0, pytest.approx(3.09))
    assert s["tried"] == "20 50" and s["margin_origin"] == "sensitivity"
    h = by(out, model="history", quantity="beta", normal_stiffness=2e3)
    assert (h["steps_per_collision"], h["within"], h["error"]) == (20.0, "yes", 1.0)
    lucky = by(out, model="static", quantity="beta", normal_stiffness=1e4)
    assert (lucky["steps_per_collision"], lucky["within"], lucky["error"], lucky["error_at"]) == \
        (NOT_REACHED, "no", 5.0, 30.0)
    straddling = by(out, model="history", quantity="beta", normal_stiffness=1e4)
    assert straddling["steps_per_collision"] == NOT_REACHED      # 3.2 > 3.09: not wholly inside
    mdot = by(out, model="static", quantity="mass_flow_rate", normal_stiffness=2e3)
    assert mdot["steps_per_collision"] == NOT_REACHED and mdot["margin"] == pytest.approx(0.8)  # 1.0 > 0.8
    rk2 = by(out, model="static rk2", quantity="beta", normal_stiffness=2e3)
    assert rk2["steps_per_collision"] == NOT_REACHED and rk2["integrator"] == "rk2"   # its N = 50 has no interval
    # the fallback 5 % where agreement.csv has no row: the lucky series' N = 30 [3, 7] is still outside
    fallback = by(resolved_n(ROWS, margin_percents(None)), model="history", quantity="beta", normal_stiffness=1e4)
    assert (fallback["steps_per_collision"], fallback["margin"]) == (15.0, pytest.approx(5.0))
    assert fallback["margin_origin"].startswith("fallback")


def test_the_pipeline_step_writes_resolved_n_csv(tmp_path, capsys):
    from granval.cli import main
    table, agreement, out = tmp_path / "softening-errors.csv", tmp_path / "agreement.csv", tmp_path / "resolved-n.csv"
    pd.DataFrame(ROWS, columns=list(SOFTENING_COLUMNS) + ["cost_h_per_simulated_s"]).to_csv(table, index=False)
    pd.DataFrame(AGREEMENT).to_csv(agreement, index=False)
    assert main(["resolved-n", str(table), "--agreement", str(agreement), "--out", str(out)]) == 0
    written = pd.read_csv(out, keep_default_na=False)
    assert tuple(written.columns) == RESOLVED_COLUMNS
    assert tuple(written.columns[:7]) == ("model", "quantity", "normal_stiffness", "steps_per_collision", "error",
                                          "margin", "within")
    static = written[(written["model"] == "static") & (written["quantity"] == "beta")]
    assert list(static["steps_per_collision"]) == ["not reached", "50"]      # k_n 1e4 first (stiffer), then 2e3
    assert "channel_smooth static beta k_n = 2000: N >= 50" in capsys.readouterr().out
    # a table that is not a softening-errors table is refused in one line
    pd.DataFrame(dict(x=[1])).to_csv(tmp_path / "bad.csv", index=False)
    assert main(["resolved-n", str(tmp_path / "bad.csv"), "--out", str(tmp_path / "r2.csv")]) == 2
    assert not (tmp_path / "r2.csv").exists()


def test_agreement_csv_records_the_margin_fraction_the_verdicts_used():
    """agreement.csv's margin_fraction and margin_scale are the Margin each row was judged with (the sweep's
    sensitivity margins here), so resolved-n's margins are Appendix A's own."""
    import numpy as np

    from granval.comparison.margins import sensitivity_margins
    from granval.reports.pipeline import agreement_table
    from test_comparison_claims import matrix_runs, sweep_runs
    rng = np.random.default_rng(2)
    sweep = sweep_runs(rng, noise=0.0001)
    table = agreement_table(sweep + matrix_runs(rng, "channel_smooth"))
    by_tag = {}
    for (_, _, tag), s in sweep:
        by_tag.setdefault(tag, []).append(s)
    margins = sensitivity_margins(by_tag, case=sweep[0][0][0])
    assert set(table["margin_origin"]) == {"sensitivity"}
    for q, m in margins.items():
        rows = table[table["quantity"] == q]
        assert len(rows) and np.allclose(rows["margin_fraction"], m.fraction) and set(rows["margin_scale"]) == {m.scale}
    percents = margin_percents(table.to_dict(orient="records"))
    assert percents[("channel_smooth", "beta")][0] == pytest.approx(100 * margins["beta"].fraction)
    assert percents[("channel_smooth", "beta")][1] == "sensitivity"
