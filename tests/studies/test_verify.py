"""granval verify: Chung & Ooi tests 1-6 against the linear model's closed forms (docs/verification-benchmarks.md).

Held-out points: the sweeps here use Psi1 values and spins other than granval verify's defaults.
"""
import numpy as np
import pandas as pd
import pytest

from granval.studies import verify as v


def test_closed_forms_are_those_derived():
    assert v.psi2_closed([0.5, 1.0, 3.0, -2.0], "history").tolist() == [-0.5, -1.0, 1.0, 0.0]
    assert v.psi2_closed([0.5, 1.9, 3.0, -3.5], "static").tolist() == [0.0, 0.0, 1.0, -1.5]
    # the spin takes K/(1+K) = 5/7 of the contact point's change
    assert v.chi2_closed(0.0, 0.5, -0.5) == pytest.approx(-5.0 / 7.0)


def _sweep(geometry, tangential, variant, n, psi1, spin_psi=None):
    """Numba rows for impacts at the given Psi1 (V_n fixed), optionally with a spin making up part of Psi1."""
    impacts = []
    for p in psi1:
        vc = p * v.MU * v.SPEED / v.KAPPA
        spin = 0.0 if spin_psi is None else spin_psi * v.MU * v.SPEED / v.KAPPA
        per_sphere = spin / v.RADIUS / (1.0 if geometry == "wall" else 2.0)
        impacts.append(v.Impact(v.SPEED, vc - spin, per_sphere))
    vel, w, _ = v.run_numba(v.impact_scene(impacts, geometry, tangential, variant, n))
    _, vc2, spin2 = v.observed(geometry, vel, w, len(impacts))
    scale = v.KAPPA / (v.MU * v.SPEED)
    psi2, chi2 = scale * vc2, scale * spin2
    chi1 = np.array([scale * v.spin_of(i, geometry) for i in impacts])
    closed = v.psi2_closed(np.asarray(psi1), tangential)
    return psi2, closed, chi2, v.chi2_closed(chi1, np.asarray(psi1), closed)


@pytest.mark.parametrize("geometry", ["wall", "pair"])
@pytest.mark.parametrize("tangential", ["history", "static"])
@pytest.mark.parametrize("variant", ["paper", "liggghts"])
def test_oblique_impacts_sit_on_the_closed_form(geometry, tangential, variant):
    psi1 = [0.37, 0.83, 1.27, 1.73, 2.61, 3.3, -1.1]
    for n in (50, 100):
        tol = v.tolerance(n, variant, "numba")
        psi2, closed, chi2, chi_closed = _sweep(geometry, tangential, variant, n, psi1, spin_psi=0.4)
        assert np.abs(psi2 - closed).max() < tol, (n, psi2, closed)
        assert np.abs(chi2 - chi_closed).max() < tol, (n, chi2, chi_closed)


def test_normal_impacts_contact_time_and_restitution_to_1e3_at_n50():
    rows = pd.DataFrame(v.normal_rows(50.0, restitutions=(1.0, 0.9, 0.6, 0.4)))
    t_err = np.abs(rows.contact_time / rows.contact_time_closed - 1)
    assert t_err.max() < 1e-3, rows
    # the ln^2 e term is resolved: without it t_c would be off by 1.3 % at e = 0.6, 3.9 % at e = 0.4
    without = np.pi / np.sqrt(np.pi ** 2 + np.log(rows.e) ** 2)
    assert (np.abs(rows.contact_time / (rows.contact_time_closed * without) - 1)[rows.e < 0.7] > 1e-2).all()
    # e within its O(1/N) onset bound (restitution_tolerance), and exactly 1 when elastic
    assert v.check(pd.DataFrame(columns=["N"]), rows) == []
    assert np.abs(rows.e_measured - 1)[rows.e == 1.0].max() < v.restitution_tolerance(50.0, 1.0)  # 3/N^2


def test_liggghts_on_the_same_impacts(liggghts):
    psi1 = [0.55, 1.6, 3.1]
    impacts = [v.Impact(v.SPEED, p * v.MU * v.SPEED / v.KAPPA) for p in psi1]
    for geometry in ("wall", "pair"):
        vel, w = v.run_liggghts_sweep(v.impact_scene(impacts, geometry, "history", "liggghts", 50.0))
        _, vc2, _ = v.observed(geometry, vel, w, len(impacts))
        psi2 = v.KAPPA * vc2 / (v.MU * v.SPEED)
        assert np.abs(psi2 - v.psi2_closed(psi1, "history")).max() < v.tolerance(50.0, "liggghts", "liggghts"), psi2


def test_liggghts_normal_impacts_are_its_laws(liggghts):
    """Tests 1-3 in LIGGGHTS: t_c and e those of the Numba engine with LIGGGHTS' laws, inside the suite's tolerances
    (t_c's with the half-step dashpot's |ln e|/2N: beyond 3/N^2 at e = 0.5)."""
    rows = pd.DataFrame(v.normal_rows(50.0, restitutions=(1.0, 0.5), engines=("numba", "liggghts")))
    assert set(zip(rows.engine, rows.variant)) == {("numba", "paper"), ("numba", "liggghts"), ("liggghts", "liggghts")}
    peers = v.normal_same_law(rows)
    assert len(peers) == 4
    assert peers.contact_time_difference.max() <= 1e-12 and peers.e_difference.max() <= 1e-12
    assert v.check(pd.DataFrame(columns=["N"]), rows) == []
    damped = rows[(rows.engine == "liggghts") & (rows.e == 0.5)]
    assert (np.abs(damped.contact_time / damped.contact_time_closed - 1) > 3.0 / 50.0 ** 2).all()


def test_cli_writes_curves_and_figures(tmp_path):
    from granval.cli import main
    assert main(["verify", "--out-dir", str(tmp_path), "--points", "3", "--numba-only"]) == 0
    oblique = pd.read_csv(tmp_path / "oblique.csv")
    assert set(oblique.test) == {4, 5, 6} and set(oblique.geometry) == {"wall", "pair"}
    assert (tmp_path / "verify-wall-history.png").stat().st_size > 10_000
    assert len(pd.read_csv(tmp_path / "normal.csv")) == 10
    # the grazing wall-impact sweep comes with it (studies/grazing.py; Numba only here)
    grazing = pd.read_csv(tmp_path / "grazing.csv")
    assert set(grazing.engine) == {"numba"} and not grazing.gains.any()
    assert (tmp_path / "grazing.png").exists()
