"""The Appendix A report's parameters table gives each departure's measured effect: the price of the preset's
(k_n, N) and of Verlet against RK2 from the softening table (granval softening-errors), or says it is not measured."""
import pandas as pd

from granval.comparison.noise import QUANTITIES
from granval.comparison.soft import SOFTENING_COLUMNS
from granval.reports.html import DEPARTURE_UNMEASURED, _departure_effects, _parameters, _price
from granval.reports.pipeline import read_softening


def rows(tag, tangential, k_n, n, *, preset="", role="ladder", integrator="verlet", error=3.0):
    out = []
    for k, q in enumerate(QUANTITIES):
        e = error + k
        out.append(dict(preset=preset, tangential=tangential, normal_stiffness=k_n, steps_per_collision=n, quantity=q,
                        error_percent=e, ci_low=e - 1.5, ci_high=e + 1.5, case="channel_smooth", engine="numba",
                        integrator=integrator, role=role, tag=tag, reference=f"numba-{tangential}-kn1e5-N50",
                        replicas=2, reference_replicas=2, level=0.9, workers=1, particles=9000,
                        particle_steps_per_simulated_s=1e9, wall_s_per_simulated_s=200.0,
                        cost_h_per_simulated_s=0.05))
    return out


def table(tmp_path):
    all_rows = (rows("numba-static", "static", 2e3, 20, preset="flow", role="preset", error=-4.0)
                + rows("numba-history", "history", 2e3, 20, preset="flow", role="preset", error=1.0)
                + rows("numba-static-rk2", "static", 2e3, 20, integrator="rk2", error=0.2)
                + rows("numba-static-kn1e4-N15", "static", 1e4, 15, error=40.0))   # a ladder point: not priced
    path = tmp_path / "softening-errors.csv"
    pd.DataFrame(all_rows)[[*SOFTENING_COLUMNS, "cost_h_per_simulated_s"]].to_csv(path, index=False)
    return read_softening(path)


def test_the_price_table_shows_the_presets_rows_and_rk2_but_not_other_ladder_points(tmp_path):
    html = _price(table(tmp_path), "flow")
    assert "static (Eq. 16)" in html and "full (Eqs. 12-15)" in html
    assert "-4.0 [-5.5, -2.5]" in html and "+1.0 [-0.5, +2.5]" in html and "+0.2 [-1.3, +1.7]" in html
    assert "rk2" in html and "40.0" not in html and "10000" not in html
    # within 5 %: static -4..+1 -> |ci| <= 5 for -4 (-5.5 no), -3 (-4.5, -1.5 yes), ... count them independently
    data = [r for r in table(tmp_path) if r["role"] == "preset" or r["integrator"] == "rk2"]
    within = sum(max(abs(r["ci_low"]), abs(r["ci_high"])) <= 5.0 for r in data)
    assert f"{within} of {len(data)} intervals lie wholly within the paper's 5 %" in html
    assert _price(table(tmp_path), "quick") .count("<tr>") == 2          # header and the RK2 row only


def test_the_parameters_table_points_to_the_price_or_says_how_to_measure_it(tmp_path):
    measured = _departure_effects(table(tmp_path), "flow")
    assert measured["k_n (N/m)"].startswith("the table below") and "RK2" in measured["integrator"]
    missing = _departure_effects(None, "flow")
    assert all("make softening PRESET=flow" in missing[k] for k in ("k_n (N/m)", "N (steps per collision)",
                                                                    "integrator"))
    assert "regime check" in missing["bed height"] and "regime check" in measured["bed height"]
    html = _parameters([], missing)
    assert "its measured effect" in html and DEPARTURE_UNMEASURED in html and "make softening PRESET=flow" in html
    assert html.count(DEPARTURE_UNMEASURED) == 3       # beads, window, averaging time; none for bed or replicas
    assert _price(None, "flow") == ""
