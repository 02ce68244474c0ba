"""The grazing wall-impact sweep (studies/grazing.py): one bead on a flat wall at mu = 0.5, both friction models,
every engine, kinetic energy after/before. Small subsets of the angles here; `granval verify` runs them all."""
import math

import numpy as np
import pandas as pd
import pytest

from granval.studies import grazing as g

ANGLES = (65.0, 76.0, 85.0)


def coulomb_sliding(angle_deg: float) -> float:
    """After/before of an impact that slides throughout (tan(angle) > (1 + K) mu (1 + e), K = m R^2 / I = 5/2):
    the normal impulse m (1 + e) v_n, the tangential one mu times it, and the spin takes K of the latter."""
    c, s = math.cos(math.radians(angle_deg)), math.sin(math.radians(angle_deg))
    dv = g.MU * (1.0 + g.RESTITUTION) * c
    return (g.RESTITUTION * c) ** 2 + (s - dv) ** 2 + 2.5 * dv ** 2


def by(rows, engine, variant, tangential):
    t = pd.DataFrame(rows)
    return t[(t.engine == engine) & (t.variant == variant) & (t.tangential == tangential)].set_index("angle_deg")


def test_the_paper_law_never_gains_energy_and_slides_on_the_closed_form():
    rows = g.sweep_rows(runs=[("numba", "paper")], angles=ANGLES, say=lambda *a: None)
    t = pd.DataFrame(rows)
    assert len(t) == 6 and not t.gains.any()
    assert (t.energy_ratio < 1.0).all() and (t.energy_ratio > 0.5).all()
    for tangential in ("static", "history"):
        own = by(rows, "numba", "paper", tangential)
        for angle in (76.0, 85.0):   # past 73.3 deg the bead slides throughout, in either model
            assert own.energy_ratio[angle] == pytest.approx(coulomb_sliding(angle), abs=2e-3), (tangential, angle)
        assert own.normal_ratio[85.0] == pytest.approx(g.RESTITUTION, abs=0.02)


def test_liggghts_on_the_sweep_equals_its_own_laws(liggghts):
    rows = g.sweep_rows(runs=[("liggghts", "liggghts"), ("numba", "liggghts")], angles=ANGLES, say=lambda *a: None)
    t = pd.DataFrame(rows)
    assert np.isfinite(t.energy_ratio).all() and not t.gains.any()
    assert set(t[t.engine == "liggghts"].engine_version) == {"LIGGGHTS-PUBLIC 3.8.0"}
    for d in g.law_differences(t):
        assert d["largest"] < 1e-9, d          # one law, two codes: round-off


def test_lammps_on_the_sweep_and_its_history_wall_fault():
    """LAMMPS' history-free wall equals its documented law; its history wall (this build: the spring scaled by the
    contact radius, docs/lammps.md) keeps the tangential speed where the documented law takes a share out. No
    energy is gained at these stiffnesses (upstream pull request #5007's +34 % is not what this build shows)."""
    rows = g.sweep_rows(runs=[("lammps", "lammps"), ("numba", "lammps")], angles=ANGLES, say=lambda *a: None)
    t = pd.DataFrame(rows)
    assert np.isfinite(t.energy_ratio).all() and not t.gains.any()
    assert all(v.startswith("22 Jul 2025") for v in t[t.engine == "lammps"].engine_version)
    differences = {d["tangential"]: d["largest"] for d in g.law_differences(t)}
    assert differences["static"] < 1e-9
    assert differences["history"] > 0.05
    lammps, documented = by(rows, "lammps", "lammps", "history"), by(rows, "numba", "lammps", "history")
    assert (lammps.tangential_ratio > 0.999).all()
    assert (documented.tangential_ratio < 0.95).all()


def test_a_gaining_engine_is_named_with_its_version_and_margin(tmp_path):
    from granval.reports.verification import section
    rows = []
    for engine, variant, version in (("numba", "paper", "granval 0.1.0"), ("lammps", "lammps", "22 Jul 2025 - Update 4")):
        for tangential in ("static", "history"):
            for angle in (70.0, 76.0):
                ratio = 1.34 if (engine, tangential, angle) == ("lammps", "history", 76.0) else 0.8
                rows.append(dict(engine=engine, variant=variant, tangential=tangential, angle_deg=angle, speed=1.0,
                                 mu=0.5, e=0.9, N=50.0, ke_before=1.0, ke_after=ratio, energy_ratio=ratio,
                                 normal_ratio=0.9, tangential_ratio=1.0, spin_after=0.0,
                                 gains=ratio > 1 + g.gain_tolerance(50.0), engine_version=version))
    table = pd.DataFrame(rows, columns=list(g.COLUMNS))
    found = g.gains(table)
    assert len(found) == 1
    assert found[0].startswith("lammps 22 Jul 2025 - Update 4 (lammps laws, history)")
    assert "+34.0 % at 76 deg" in found[0] and "#5007" in found[0]
    table.to_csv(tmp_path / "grazing.csv", index=False)
    page = section(tmp_path)
    assert "Energy gained: lammps 22 Jul 2025 - Update 4" in page and "<b>1.3400</b>" in page
    # and a sweep without a gain says so
    table.loc[table.energy_ratio > 1, "energy_ratio"] = 0.99
    table["gains"] = False
    assert g.gains(table) == []
    table.to_csv(tmp_path / "grazing.csv", index=False)
    assert "No engine gains energy" in section(tmp_path)


def test_verify_grazing_only_writes_the_table_and_the_figure(tmp_path):
    from granval.cli import main
    assert main(["verify", "--grazing-only", "--numba-only", "--out-dir", str(tmp_path)]) == 0
    t = pd.read_csv(tmp_path / "grazing.csv")
    assert list(t.columns) == list(g.COLUMNS)
    assert set(t.engine) == {"numba"} and set(t.variant) == {"paper", "liggghts", "lammps"}
    assert sorted(t.angle_deg.unique()) == list(g.ANGLES) and set(t.tangential) == {"static", "history"}
    assert (tmp_path / "grazing.png").stat().st_size > 10_000
