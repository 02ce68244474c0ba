"""The measured critical height in the curtain report's Fig. 10 section (issue 39): `granval drain` writes
RUN.drain.json, and the report sets its H_c beside the ladder's bed, or says "not measured"; the softening study's
resolved-n.csv in the same section."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from granval.reports.curtain import critical_height_sentence, critical_height_table, resolved_section, soft_section
from granval.reports.pipeline import read_soft_table, soft_table
from synthetic import write_motion

from test_soft_ladder import exit_run

SCENES = Path(__file__).resolve().parents[2] / "scenes"


def drain_result(critical=0.15, angle=60.0, tallest=0.3):
    """RUN.drain.json as `granval drain` writes it (comparison/drain.py drain_summary): heights on the surface."""
    return dict(run="runs/quick/hopper_drain-a60.numba.h5", scene="hopper_drain", angle=angle, height_measure="surface",
                critical_height=critical, critical_top=critical + 0.01, tallest_bed_height=tallest,
                tallest_bed_top=tallest + 0.01, lowest_bed_height=0.02, plateau_rate=0.08,
                plateau_err=0.001, slope=0.0, tolerance=0.05, windows=20, beverloo_low=0.07, beverloo_high=0.09,
                paper_rate=None)


@pytest.fixture()
def table(tmp_path):
    """Fig. 10's ladder at alpha = 60 deg on a bed 37 cm high (test_soft_ladder's exit runs)."""
    ref = exit_run("numba-static-kn1e5-N50", 1)
    runs = [exit_run("numba-static-kn1e5-N50", 2)]
    runs += [exit_run("numba-static-kn2e3-N15", k, 1.15, k_n=2e3, n=15) for k in (1, 2)]
    path = tmp_path / "soft-errors.csv"
    soft_table(ref, runs).to_csv(path, index=False)
    return read_soft_table(path)


def test_the_measured_critical_height_stands_beside_the_bed(table):
    below = critical_height_sentence(table, drain_result(critical=0.15))
    assert "The bed's surface (the bed height defined under" in below
    assert "at least 36 cm above the slit in every frame of every run" in below
    assert "above the measured H<sub>c</sub> and above the paper's critical height of about 20 cm" in below
    assert "15.0 cm, measured by granval drain on the draining hopper at &alpha; = 60 deg" in below
    assert "drained from 30 cm" in below
    # a critical height above the bed: the sentence says the bed is not above it
    above = critical_height_sentence(table, drain_result(critical=0.45, tallest=0.6))
    assert "<b>not above</b> the measured H<sub>c</sub>" in above and "45.0 cm" in above
    rows = critical_height_table(table, drain_result(critical=0.15))
    assert "<td>36.1</td>" in rows and "<td>37.0</td>" in rows and "<td>15.0</td>" in rows and "&asymp; 20" in rows
    # a drain written before the surface was its measure (bead tops, no height_measure) stands beside no surface
    older = {k: v for k, v in drain_result(critical=0.15).items() if k not in ("height_measure", "critical_top")}
    text = critical_height_sentence(table, older)
    assert "on the bead tops" in text and "measured H<sub>c</sub>" not in text
    assert "not measured" in critical_height_table(table, older)


def test_exit_statistics_made_before_the_surface_record_no_bed_to_set_beside_h_c(table):
    """Their bed height was the bead tops' 0.95 quantile: not the surface H_c is measured on, so not compared."""
    from test_soft_ladder import exit_run
    ref = exit_run("numba-static-kn1e5-N50", 1)
    for run in [ref]:
        del run["info"]["bed_low"], run["info"]["bed_measure"]
    older = soft_table(ref, [])
    assert older["bed_low"].isna().all() and older["bed_height"].isna().all()
    text = critical_height_sentence(older, drain_result())
    assert "The runs record no bed surface" in text and "measured H<sub>c</sub>" not in text


def test_without_a_drain_at_the_ladders_angle_it_reads_not_measured(table):
    none = critical_height_sentence(table, None)
    assert "critical height of this hopper is not measured" in none and "make hopper-drain-a60" in none
    assert "measured H<sub>c</sub>" not in none            # no comparison with a number that is not there
    other = critical_height_sentence(table, drain_result(angle=49.4))
    assert "not measured at &alpha; = 60 deg (the draining hopper given ran at 49.4 deg)" in other
    assert "not measured" in critical_height_table(table, None)
    text = soft_section(table, None)
    assert "not measured" in text and "resolved-n.csv" in text


def test_the_soft_section_carries_the_drain_and_the_resolved_n_table(table):
    resolved = pd.DataFrame([dict(model="static", quantity="beta", normal_stiffness=2e3, steps_per_collision="50",
                                  error=1.0, margin=3.09, within="yes", case="channel_smooth", engine="numba",
                                  tangential="static", integrator="verlet", error_at=50.0, ci_low=-0.5, ci_high=2.5,
                                  tried="20 50", margin_origin="sensitivity"),
                             dict(model="history", quantity="beta", normal_stiffness=2e3,
                                  steps_per_collision="not reached", error=4.0, margin=3.09, within="no",
                                  case="channel_smooth", engine="numba", tangential="history",
                                  integrator="verlet", error_at=50.0, ci_low=3.5, ci_high=4.5, tried="20 50",
                                  margin_origin="fallback (no agreement.csv margin)")])
    text = soft_section(table, drain_result(), resolved)
    assert "15.0 cm, measured by granval drain" in text
    assert "N &ge; 50" in text and "not reached" in text and "+4.00 [+3.50, +4.50] at N = 50" in text
    assert "channel_smooth, static: 1 of 1" in text and "channel_smooth, history: 0 of 1" in text
    assert "explicit 5 % fallback" in resolved_section(resolved)


def test_granval_drain_writes_the_result_the_report_reads(tmp_path):
    """A column sinking at a constant rate above hc = 0.15 m and slower below (as test_comparison_drain's)."""
    from granval.cli import main
    r, spacing, speed, hc, h0 = 1.5e-3, 2e-3, 0.05, 0.15, 0.4
    t = np.arange(241) / 30.0
    h = np.empty_like(t)
    h[0] = h0
    for k in range(1, len(t)):
        x = h[k - 1]
        for _ in range(100):
            x -= (t[1] - t[0]) / 100 * speed * min(1.0, x / hc)
        h[k] = x
    y0 = np.arange(spacing, h0 + 1e-12, spacing) - r
    pos = np.zeros((len(t), len(y0), 3))
    pos[..., 1] = y0[None, :] - (h0 - h)[:, None]
    text = (SCENES / "hopper_drain.toml").read_text()
    run = write_motion(tmp_path / "hopper_drain.numba.h5", t, pos, radius=np.full(len(y0), r),
                       attrs=dict(scene=text, preset=""))
    assert main(["drain", str(run), "--tolerance", "0.1"]) == 0
    result = json.loads((tmp_path / "hopper_drain.numba.drain.json").read_text())
    assert result["scene"] == "hopper_drain" and result["angle"] == pytest.approx(49.4)
    assert 0.85 * hc <= result["critical_height"] <= 1.05 * hc
    assert result["tallest_bed_height"] == pytest.approx(h0, abs=0.03)
    assert result["beverloo_low"] < result["beverloo_high"]
    assert result["paper_rate"] == pytest.approx(0.1573, rel=1e-3)
