"""granval accuracy's bookkeeping: each friction model against its own resolved run, CSV and figure re-made."""
import csv

import pytest

from granval.studies.accuracy import REFERENCE, cases, from_csv, name_of


def row(tangential, N, integrator="verlet", flow=0.06, cpu=10.0):
    c = dict(REFERENCE, N=N, integrator=integrator, tangential=tangential)
    return dict(case=name_of(c), **c, cpu_s=cpu, wall_s=cpu, e=0.97, e_error=1e-3 / N, flow_rate=flow,
                flow_err=0.002, v_exit=-0.4, beta_exit=0.28)


def test_errors_are_taken_against_the_same_friction_models_reference(tmp_path, capsys):
    rows = [row("static", 50, cpu=40.0), row("static", 15, flow=0.063, cpu=13.0),
            row("history", 50, flow=0.072, cpu=36.0), row("history", 15, flow=0.0756, cpu=12.0),
            row("static", 15, "rk2", flow=0.057, cpu=23.0), row("static", 50, "rk2", cpu=70.0)]
    path = tmp_path / "accuracy.csv"
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    out = {r["case"]: r for r in from_csv(path, out_dir=tmp_path)}
    assert out["kn1e5-N15-verlet-static"]["flow_error"] == pytest.approx(0.05)
    assert out["kn1e5-N15-verlet-history"]["flow_error"] == pytest.approx(0.05)  # 0.0756 vs 0.072, not vs 0.06
    assert out["kn1e5-N15-verlet-history"]["reference"] == "kn1e5-N50-verlet-history"
    assert out["kn1e5-N15-rk2-static"]["reference"] == "kn1e5-N50-verlet-static"
    assert out["kn1e5-N50-verlet-static"]["flow_error"] == 0.0
    printed = capsys.readouterr().out
    assert "speed-up 3.08x" in printed                                    # 40 s / 13 s of one core
    assert (tmp_path / "accuracy.png").stat().st_size > 20_000
    again = list(csv.DictReader(open(tmp_path / "accuracy.csv")))
    assert {r["reference"] for r in again} == {"kn1e5-N50-verlet-static", "kn1e5-N50-verlet-history"}


def test_a_sweep_without_a_models_reference_is_refused(tmp_path):
    rows = [row("static", 50), row("history", 15)]
    path = tmp_path / "accuracy.csv"
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    with pytest.raises(ValueError, match="kn1e5-N50-verlet-history"):
        from_csv(path, out_dir=tmp_path)


@pytest.mark.parametrize("quick", [True, False])
def test_every_model_of_the_sweep_has_its_reference_run(quick):
    """`finish` measures each friction model against its own resolved run: the sweep must contain it (the quick
    sweep once ran its history case without one, and `make main` stopped at the end of the study)."""
    ref = dict(REFERENCE, k_n=1.0e4) if quick else REFERENCE
    names = {name_of(c) for c in cases(quick)}
    for tangential in {c["tangential"] for c in cases(quick)}:
        assert name_of(dict(ref, tangential=tangential)) in names, tangential
