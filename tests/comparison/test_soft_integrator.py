"""Integrator points in the softening study (issue 39: each point a (k_n, N, integrator, friction model)): an RK2
run (the run matrix's tag word rk2, tests/granval/test_matrix_rk2.py) judged as its own setting against velocity
Verlet's resolved reference of its friction model, kept apart in resolved-n.csv and in Fig. 10's table."""
from __future__ import annotations

import pytest

from granval.comparison.resolved import margin_percents, resolved_n
from granval.comparison.soft import cheapest_within, ladder_rows, softening_rows

from test_soft_ladder import channel_run, exit_run

DT50 = 1e-6                     # the synthetic runs' dt at N = 50; dt = tau / N, so N = 15 steps 50/15 as long
DT15 = DT50 * 50 / 15


def rk2(run):
    run["info"]["integrator"] = "rk2"
    return run


def test_an_rk2_point_is_judged_against_verlets_reference_and_kept_apart():
    # the RK2 run at the resolved setting comes first: still Verlet's run is the reference
    runs = [rk2(channel_run("numba-static-kn1e5-N50-rk2", k, 1.001)) for k in (1, 2)]
    runs += [channel_run("numba-static-kn1e5-N50", k) for k in (1, 2)]
    runs += [channel_run("numba-static-kn1e5-N15", k, 1.08, n=15, dt=DT15) for k in (1, 2)]
    runs += [rk2(channel_run("numba-static-kn1e5-N15-rk2", k, 1.04, n=15, dt=DT15)) for k in (1, 2)]
    rows = softening_rows(runs)
    by = {(r["tag"], r["quantity"]): r for r in rows}
    assert by[("numba-static-kn1e5-N50", "beta")]["role"] == "reference"
    for tag, integrator, error in (("numba-static-kn1e5-N50-rk2", "rk2", 0.1), ("numba-static-kn1e5-N15", "verlet", 8.0),
                                   ("numba-static-kn1e5-N15-rk2", "rk2", 4.0)):
        r = by[(tag, "beta")]
        assert (r["role"], r["integrator"], r["reference"]) == ("ladder", integrator, "numba-static-kn1e5-N50")
        assert r["error_percent"] == pytest.approx(error, abs=1e-9)
    # the cheapest setting within 5 % names the integrator: RK2 at N = 15 (4 %), not Verlet at N = 15 (8 %), nor
    # RK2 at N = 50 (within, but 50/15 the particle-steps)
    best = cheapest_within(rows, cost="particle_steps_per_simulated_s")
    assert [(b["tag"], b["integrator"], b["steps_per_collision"]) for b in best] == \
        [("numba-static-kn1e5-N15-rk2", "rk2", 15.0)]
    # resolved-n: two models, Verlet's and RK2's, each with its own N
    resolved = resolved_n(rows, margin_percents(None))
    beta = {r["model"]: r for r in resolved if r["quantity"] == "beta"}
    assert set(beta) == {"static", "static rk2"}
    assert beta["static"]["steps_per_collision"] == "not reached"       # 8 % > 5 % at the only N tried
    assert beta["static rk2"]["steps_per_collision"] == 15.0 and beta["static rk2"]["tried"] == "15 50"


def test_without_a_verlet_run_at_the_resolved_setting_the_rk2_run_is_the_reference():
    runs = [rk2(channel_run("numba-static-kn1e5-N50-rk2", k)) for k in (1, 2)]
    runs += [channel_run("numba-static-kn1e5-N15", k, 1.08, n=15, dt=DT15) for k in (1, 2)]
    rows = softening_rows(runs)
    assert {r["reference"] for r in rows} == {"numba-static-kn1e5-N50-rk2"}


def test_a_run_that_records_no_integrator_takes_its_tags():
    runs = [channel_run("numba-static-kn1e5-N50", k) for k in (1, 2)]
    runs += [channel_run("numba-static-kn1e5-N15-rk2", k, 1.04, n=15, dt=DT15) for k in (1, 2)]
    for r in runs[2:]:
        del r["info"]["integrator"]          # statistics written before runs recorded it
    rows = {r["tag"]: r for r in softening_rows(runs)}
    assert rows["numba-static-kn1e5-N15-rk2"]["integrator"] == "rk2"
    assert rows["numba-static-kn1e5-N50"]["integrator"] == "verlet"


def test_fig10s_table_carries_each_tags_integrator():
    ref = exit_run("numba-static-kn1e5-N50", 1)
    runs = [exit_run("numba-static-kn1e5-N50", 2), exit_run("numba-static-kn1e5-N15", 1, 1.1, n=15),
            exit_run("numba-static-kn1e5-N15", 2, 1.1, n=15)]
    runs += [rk2(exit_run("numba-static-kn1e5-N15-rk2", k, 1.05, n=15)) for k in (1, 2)]
    rows = {r["tag"]: r for r in ladder_rows(ref, runs)}
    assert rows["numba-static-kn1e5-N50"]["reference"]
    assert rows["numba-static-kn1e5-N15"]["integrator"] == "verlet"
    r = rows["numba-static-kn1e5-N15-rk2"]
    assert (r["integrator"], r["judged_against"]) == ("rk2", "numba-static-kn1e5-N50")
    assert r["beta_error"] == pytest.approx(5.0, abs=1e-9)


@pytest.fixture()
def rk2_table(tmp_path):
    """The quick Fig. 10 ladder's shape with its RK2 points: static at k_n = 1e5 and 2e3, N = 15."""
    from granval.reports.pipeline import read_soft_table, soft_table
    ref = exit_run("numba-static-kn1e5-N50", 1)
    runs = [exit_run("numba-static-kn1e5-N50", 2), exit_run("numba-history-kn1e5-N50", 1, 1.05),
            exit_run("numba-history-kn1e5-N50", 2, 1.05)]
    for k in (1, 2):
        runs += [exit_run("numba-static-kn1e5-N15", k, 1.08, n=15),
                 exit_run("numba-history-kn1e5-N15", k, 1.05 * 1.01, n=15),
                 exit_run("numba-static-kn2e3-N15", k, 1.15, k_n=2e3, n=15),
                 exit_run("numba-history-kn2e3-N15", k, 1.05 * 1.12, k_n=2e3, n=15),
                 rk2(exit_run("numba-static-kn1e5-N15-rk2", k, 1.04, n=15)),
                 rk2(exit_run("numba-static-kn2e3-N15-rk2", k, 1.145, k_n=2e3, n=15))]
    path = tmp_path / "soft-errors.csv"
    soft_table(ref, runs).to_csv(path, index=False)
    return read_soft_table(path)


def test_the_fig10_section_sets_each_rk2_point_beside_verlets_and_keeps_it_out_of_the_papers_series(rk2_table):
    from granval.comparison.soft import free_fall_scale
    from granval.reports.curtain import resolution_table, scaled_section, soft_findings, soft_section
    text = soft_findings(rk2_table)
    # the softest point and the time step alone are Verlet's (the scenes' integrator, the curtain's too)
    assert "m-dot +15.0 %" in text and "the static model's m-dot is off by +8.0 &plusmn;" in text
    # each RK2 point against Verlet's at the same (k_n, N): 4 % against 8 % is smaller beyond the noise (se ~1.4 %);
    # at the softest the two differ by 0.5 % (inside the noise)
    at_stiff = next(s for s in text.split("With the paper's integrator")[1:] if "100000 N/m" in s)
    at_soft = next(s for s in text.split("With the paper's integrator")[1:] if "2000 N/m" in s)
    assert "m-dot +4.0 &plusmn;" in at_stiff and "Verlet's m-dot +8.0 &plusmn;" in at_stiff
    assert "RK2's m-dot error is the smaller" in at_stiff
    assert "does not move m-dot's error beyond the noise" in at_soft
    # the models side by side hold Verlet's rows alone: at 1e5, static +8 against history +1
    assert "+7.0 points" in resolution_table(rk2_table)
    assert "Numba, static, RK2" in soft_section(rk2_table)
    # Fig. 11 scales by the softest Verlet run's errors (+15 %), not an RK2 run's
    from test_curtain_soft_report import curtain_stats
    measured, rk2_s = (100 * 0.43 * float(free_fall_scale(0.0381, 0.3, e, e)) for e in (0.15, 0.145))
    assert f"{measured:.1f}" != f"{rk2_s:.1f}"
    assert f"becomes <b>{measured:.1f} %</b>" in scaled_section(curtain_stats(), rk2_table)
