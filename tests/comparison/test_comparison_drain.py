"""The draining hopper's analysis (Section 3.2) on a prescribed drain with a known critical height and rate."""
import numpy as np
import pytest

from granval.comparison.drain import beverloo_band, beverloo_slot_rate, drain_analysis
from synthetic import lattice_drain
from granval.trajectory import read_trajectory

R = 1.5e-3
SECTION = 8 * 3 * (2 * R) ** 2     # lattice_drain's bed: 8 x 3 beads across
FLOOR = 0.02


def test_plateau_rate_and_critical_height_are_recovered(tmp_path):
    traj = read_trajectory(lattice_drain(tmp_path / "drain.h5", duration=10.0, spread=True))
    mass = traj.mass[0]
    drain = drain_analysis(traj, 0.0, cross_section=SECTION, floor=FLOOR, window=0.2, t_start=0.2, tolerance=0.1)
    expected = 24 * mass / (2 * R) * 0.045               # mass per metre of bed times the sinking speed
    assert drain.plateau_rate == pytest.approx(expected, rel=0.03)
    # 10 % below the plateau at H = 0.9 hc: the detected height lies between that and hc (one window apart)
    assert 0.85 * 0.15 <= drain.critical_height <= 1.05 * 0.15
    assert abs(drain.slope) * 0.25 < 0.03 * expected     # flat above the critical height
    low = drain.history[drain.history["bed_height"] < 0.07]
    assert len(low) > 3 and (low["mass_flow_rate"] < 0.75 * expected).all()  # clearly falling below it (H / hc < 0.47)


def test_a_drain_too_short_for_windows_is_refused(tmp_path):
    traj = read_trajectory(lattice_drain(tmp_path / "short.h5", duration=0.6))
    with pytest.raises(ValueError, match="windows"):
        drain_analysis(traj, 0.0, cross_section=SECTION, floor=FLOOR, window=0.2, t_start=0.2)


def test_beverloo_slot_rate_for_the_papers_slit():
    """The 1.3 cm x 2.18 cm slit with 3 mm glass beads: 0.07-0.09 kg/s (docs/verification.md)."""
    rate = beverloo_slot_rate(density=2600.0, packing=0.6, gravity=9.81, slit_width=0.013, slit_length=0.0218,
                              diameter=0.003, c=1.03, k=1.4)
    assert 0.065 < rate < 0.09
    lo, hi = beverloo_band(density=2600.0, gravity=9.81, slit_width=0.013, slit_length=0.0218, diameter=0.003)
    assert lo < rate < hi and hi / lo < 1.5
    # W ~ (b - kD)^1.5: twice the free width gives 2^1.5 times the rate (L held fixed)
    wide = beverloo_slot_rate(density=2600.0, packing=0.6, gravity=9.81, slit_width=2 * 0.013 - 1.4 * 0.003,
                              slit_length=0.0218, diameter=0.003, c=1.03, k=1.4)
    assert wide / rate == pytest.approx(2 ** 1.5, rel=1e-12)
    with pytest.raises(ValueError, match="narrower"):
        beverloo_slot_rate(density=2600.0, packing=0.6, gravity=9.81, slit_width=0.004, slit_length=0.0218,
                           diameter=0.003)


def test_rose_tanaka_fit_recovers_a_and_uses_the_largest_angles():
    from granval.comparison.drain import rose_tanaka_factor, rose_tanaka_fit
    alpha = np.array([30.0, 45.0, 55.0, 65.0])
    rate = 0.149 * rose_tanaka_factor(alpha)
    rate[0] *= 0.5                                   # funnel flow at a shallow angle: off the relation, not fitted
    assert rose_tanaka_fit(alpha, rate) == pytest.approx(0.149, rel=1e-12)
    assert rose_tanaka_factor(45.0) == pytest.approx(1.0)
    assert rose_tanaka_factor(60.0) > rose_tanaka_factor(50.0)   # steeper plates drain faster
    with pytest.raises(ValueError, match="largest"):
        rose_tanaka_fit([50.0], [0.07])


def test_rose_tanaka_figure_from_run_statistics(tmp_path, capsys):
    """The pipeline's Fig. 2 from per-run statistics (angle from the run facts, rate from the slit flow)."""
    from granval.comparison.drain import rose_tanaka_factor
    from granval.reports.pipeline import rose_tanaka
    runs = [((f"channel_smooth-a{a:g}", "numba-static"),
             dict(info=dict(angle=a), flow=dict(rate=0.1 * float(rose_tanaka_factor(a)), err=0.001)))
            for a in (45.0, 55.0, 65.0)]
    rose_tanaka(runs, out=tmp_path / "fig2.png", title="t")
    assert (tmp_path / "fig2.png").stat().st_size > 10_000
    printed = capsys.readouterr().out
    assert "A = 0.1 kg/s" in printed and printed.count("+0.0 %") == 3


def test_granval_drain_reports_plateau_critical_height_and_the_papers_rate(tmp_path, capsys):
    """`granval drain` on a run of the paper's channel (the scene text stored in the run, as both engines do)."""
    from pathlib import Path

    from granval.cli import main
    text = (Path(__file__).resolve().parents[2] / "scenes" / "hopper_drain.toml").read_text()
    run = lattice_drain(tmp_path / "drain.h5", attrs=dict(scene=text, preset=""))
    assert main(["drain", str(run)]) == 0
    printed = capsys.readouterr().out
    assert "critical height" in printed and "Beverloo slot rate" in printed
    assert "the paper's DEM (Eq. 19, A = 0.149 kg/s) at alpha = 49.4 deg: 0.1573" in printed
    assert (tmp_path / "drain.drain.png").stat().st_size > 10_000 and (tmp_path / "drain.drain.csv").exists()
