"""granval verify's LAMMPS part: Chung & Ooi tests 1-6 in LAMMPS (gran/hooke(/history), wall/gran), against the
closed forms with the suite's tolerances and against the Numba engine running LAMMPS' documented laws (variant
"lammps"), and the verification report's LAMMPS column. Three impacts per sweep (Psi1 sticking and sliding, with
and without spin), two restitutions: a LAMMPS run is about a second."""
import math

import numpy as np
import pandas as pd
import pytest

from granval.lammps_inputs.runner import find_lmp
from granval.studies import verify as v


@pytest.fixture(scope="module")
def tables():
    find_lmp()                      # LAMMPS is a dependency of the project: missing, this fails loudly
    runs = [("numba", "lammps"), ("lammps", "lammps")]
    oblique = pd.DataFrame(v.oblique_rows(n=50.0, psi_count=3, say=lambda *a: None, runs=runs))
    normal = pd.DataFrame(v.normal_rows(50.0, restitutions=(1.0, 0.5), engines=("numba", "lammps")))
    return oblique, normal


def test_lammps_sits_on_the_closed_forms_and_equals_its_laws(tables):
    oblique, normal = tables
    lammps = oblique[oblique.engine == "lammps"]
    assert set(zip(lammps.geometry, lammps.tangential)) == {(g, t) for g in ("wall", "pair")
                                                            for t in ("history", "static")}
    assert len(lammps) == 4 * 9 and (lammps.engine_version.str.contains("2025")).all()
    # the pair styles and the history-free wall: on the closed form, and LAMMPS' documented law to round-off
    sound = lammps[~((lammps.geometry == "wall") & (lammps.tangential == "history"))]
    assert not v.off_closed_form(sound).any()
    both = v.same_law(oblique)
    assert len(both) == len(lammps)
    history_wall = (both.geometry == "wall") & (both.tangential == "history")
    assert both.law_difference[~history_wall].max() <= v.SAME_LAW_TOLERANCE
    # tests 1-3: LAMMPS' t_c and e are those of its laws in the Numba engine, and within the suite's tolerances
    peers = v.normal_same_law(normal)
    assert len(peers) == 4
    assert peers.contact_time_difference.max() <= 1e-12 and peers.e_difference.max() <= 1e-12
    assert v.check(pd.DataFrame(columns=["N"]), normal) == []


def test_lammps_history_wall_is_named_as_not_its_documented_law(tables):
    """Measured, not assumed: the history wall's impacts are off the closed form where the Numba engine running
    LAMMPS' documented law is on it, so that group is named (a finding, not a failure); its impacts leave Psi and
    chi almost unchanged (a wall nearly without friction: the radius-scaled spring of docs/lammps.md)."""
    oblique, normal = tables
    faults = v.peer_faults(oblique)
    assert [(f["engine"], f["tangential"], f["geometry"]) for f in faults] == [("lammps", "history", "wall")]
    fault = faults[0]
    assert fault["off"] >= 6 and fault["error"] > 1.0 and fault["law_difference"] > 0.5
    assert fault["psi_change"] < 0.01 and fault["chi_change"] < 0.01
    own = oblique[(oblique.engine == "numba") & (oblique.geometry == "wall") & (oblique.tangential == "history")]
    assert not v.off_closed_form(own).any()
    # the named group is not counted off; by the same rule a LAMMPS pair point moved off is named too, and a point
    # of the Numba engine moved off is counted
    assert v.check(oblique, normal) == []
    moved = oblique.copy()
    k = moved.index[(moved.engine == "lammps") & (moved.geometry == "pair") & (moved.tangential == "static")][0]
    moved.loc[k, "psi2"] += 1.0
    assert [(f["geometry"], f["tangential"]) for f in v.peer_faults(moved)] == [("wall", "history"),
                                                                                ("pair", "static")]
    moved = oblique.copy()
    k = moved.index[(moved.engine == "numba") & (moved.geometry == "pair")][0]
    moved.loc[k, "psi2"] += 1.0
    assert len(v.check(moved, normal)) == 1


def test_the_half_step_dashpot_shortens_the_contact_at_first_order(tables):
    """LAMMPS' dashpot sees Verlet's half-step velocity: t_c falls by gamma dt/2 (1 - gamma^2/w_d^2), beyond the
    paper's 3/N^2, inside the tolerance that adds |ln e|/2N for such laws; elastic, the delay is nothing."""
    _, normal = tables
    lammps = normal[normal.engine == "lammps"]
    error = lammps.contact_time / lammps.contact_time_closed - 1.0
    damped = lammps.e == 0.5
    g = -math.log(0.5) / math.pi            # gamma / w_d
    predicted = math.log(0.5) / (2 * 50.0) * (1 - g * g)
    assert (np.abs(error[damped]) > 3.0 / 50.0 ** 2).all()
    assert np.allclose(error[damped], predicted, rtol=0.1), (error[damped].tolist(), predicted)
    assert (np.abs(error[~damped]) < 3.0 / 50.0 ** 2).all()
    assert v.normal_tolerance(50.0, 0.5, "lammps") > np.abs(error[damped]).max()


def test_the_report_shows_the_lammps_column(tables, tmp_path):
    from granval.reports.verification import section
    oblique, normal = tables
    oblique.to_csv(tmp_path / "oblique.csv", index=False)
    normal.to_csv(tmp_path / "normal.csv", index=False)
    text = section(tmp_path)
    assert "<th>LAMMPS</th>" in text and "<th>Numba, LAMMPS laws</th>" in text
    assert "Not the documented law: lammps 22 Jul 2025" in text and "(history, wall)" in text
    assert "lammps (lammps)" in text          # tests 1-3 rows of LAMMPS
