"""Section 4: `make curtain PRESET=ci` from a clean folder (beds, runs, statistics, figures, report: Figs. 6-11),
and what the curtain's statistics, the k_n study, the soft-particle errors and the report say (the definitions on
inputs of known form: tests/comparison/test_comparison_curtain.py)."""
import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from appendix_ci import ROOT, clean_env

FIGURES = ("fig6", "fig7", "fig8", "width", "fig9", "fig10", "fig11")
PICTURES = ("scene-curtain", "frames-curtain")     # granval snapshot of the curtain run, as Appendix A's


def make(base, *targets, check=True):
    # -j2: the curtain, the k_n study and the channel are independent runs, one thread each (CI has two cores)
    cmd = ["make", "-j2", "-C", str(ROOT), f"RUNS={base / 'runs'}", f"BUILD={base / 'build'}", "PRESET=ci",
           f"VENV_PYTHON={sys.executable}", f"GRANVAL={sys.executable} -m granval.cli", *targets]
    done = subprocess.run(cmd, capture_output=True, text=True, env=clean_env(), timeout=900)
    if check:
        assert done.returncode == 0, f"make failed:\n{done.stdout[-3000:]}\n{done.stderr[-3000:]}"
    return done


@pytest.fixture(scope="module")
def curtain(tmp_path_factory):
    """The folder `make curtain PRESET=ci` built into: runs/ci/... and build/curtain-ci.html, .pdf."""
    if shutil.which("chromium") is None:
        pytest.fail("make curtain prints its PDF with chromium: install it (make install-report-tools)")
    base = tmp_path_factory.mktemp("curtain")
    make(base, "curtain")
    return base


def stats_of(base):
    return json.loads((base / "runs/ci/curtain.r1.numba-static.curtain.json").read_text())


def test_make_curtain_builds_every_figure_and_is_then_up_to_date(curtain):
    for name in FIGURES:
        png = curtain / f"runs/ci/figures/curtain-{name}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000, png
    for name in PICTURES:
        png = curtain / f"runs/ci/figures/{name}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000, png
    assert (curtain / "build/curtain-ci.pdf").read_bytes().startswith(b"%PDF")
    again = make(curtain, "-q", "curtain", check=False)
    assert again.returncode == 0, "a second `make curtain` must have nothing to redo"


def test_curtain_statistics_fall_and_thin_below_the_slit(curtain):
    s = stats_of(curtain)
    rows = pd.DataFrame(s["rows"])
    assert len(rows) == 3 and s["heights_from"] == "rows"          # the ci curtain is 3 mm: three 10 D rows
    assert list(rows["partial"]) == [False, False, True]             # the third cut at the box's bottom, 0.6 of 10 D
    assert rows["samples"].iloc[2] < rows["samples"].iloc[1]
    assert [h["iy"] for h in s["heights"]] == list(rows["iy"].iloc[:2])   # the partial row is no height
    assert rows["y"].is_monotonic_decreasing and rows["y_hi"].iloc[0] == pytest.approx(s["setting"]["slit_y"])
    top, low = rows.iloc[0], rows.iloc[1]                            # the lowest whole row
    assert top["beta_centre"] > low["beta_centre"] > 0.0            # dilation as the beads accelerate
    assert 0.1 < top["beta_centre"] < 0.74                           # a dense curtain, below close packing
    assert np.hypot(top["u_std"], top["v_std"]) > np.hypot(low["u_std"], low["v_std"])   # confined near the exit
    assert low["v_mean"] < top["v_mean"] < 0                         # falling, faster further down
    assert 0 < top["width"] < 2 * s["scale"]["half_width"]
    assert s["flow"]["rate"] > 3 * s["flow"]["err"] > 0
    grid = pd.DataFrame(s["grid"])
    sparse = grid["n"] < 10
    assert sparse.any() and grid.loc[sparse, ["u_mean", "v_std"]].isna().all().all()
    assert grid.loc[~sparse, ["u_mean", "v_std"]].notna().all().all()
    assert s["scale"]["free_particles"] == 2500 and s["scale"]["normal_stiffness"] == 32.0


def test_curtain_report_puts_the_run_next_to_the_paper_and_the_experiment(curtain):
    s = stats_of(curtain)
    text = (curtain / "build/curtain-ci.html").read_text()
    assert len(re.findall(r'src="data:image/png;base64,', text)) == len(FIGURES) + len(PICTURES)
    assert "<h2>The scenes</h2>" in text
    assert not re.search(r'(src|href)="(https?:|file:|/)', text), "the report must open offline, on its own"
    for paper in ("&asymp; 60 %", "Gaussian-like by y = -19.3 mm", "43 %", "&asymp; 4 mm", "21 &plusmn; 2 %",
                  "2 mm", "about half the paper's simulated rate", "confined near the exit"):
        assert paper in text, paper
    rows = pd.DataFrame(s["rows"])
    assert f"{100 * rows['beta_centre'].iloc[0]:.1f} %" in text      # this run's number beside the paper's
    assert f"{s['flow']['rate']:.4g} &plusmn;" in text
    assert "preset <b>ci</b>" in text and "lies below this domain" in text and "not reached" in text
    assert "does not reach the curtain's midpoint" in text
    assert f"<b>{s['info']['run_seconds']:.1f} s</b> of warm run time" in text and "(at rest)" in text
    assert "1.5e+06" in text or "1.5e6" in text                       # the paper's particle count in the scale table
    if shutil.which("pdftotext"):
        pdf = subprocess.run(["pdftotext", str(curtain / "build/curtain-ci.pdf"), "-"], capture_output=True,
                             text=True, check=True).stdout
        assert "the particle curtain" in pdf and "43 %" in pdf


def test_fig9_the_stiffest_curtain_is_narrower_than_the_softest(curtain):
    from granval.comparison.soft import kn_row
    runs = sorted((json.loads(p.read_text()) for p in (curtain / "runs/ci").glob("curtain-d3.r1.*.curtain.json")),
                  key=lambda s: s["scale"]["normal_stiffness"])
    assert [s["scale"]["normal_stiffness"] for s in runs] == [0.05, 0.5, 32.0]
    assert all(s["scale"]["depth_diameters"] == pytest.approx(3.0, rel=0.05) for s in runs)   # the paper's 3 D
    # ci's 2500 beads in 0.69 mm of depth, scaled to 3 D = 0.3465 mm: the bed keeps its height
    assert all(s["scale"]["free_particles"] == round(2500 * 3 * 115.5e-6 / 0.00069) for s in runs)
    (soft, reached), (stiff, _) = kn_row(runs[0]), kn_row(runs[-1])
    # -38.1 mm lies below the domain: the lowest whole row (the partial one below it is never read)
    assert not reached and soft["iy"] == pd.DataFrame(runs[0]["rows"])["iy"].iloc[-2] and not soft["partial"]
    assert stiff["sigma"] < soft["sigma"] and stiff["width"] < soft["width"]
    assert 0 < stiff["sigma_err"] < 0.2 * stiff["sigma"]
    text = (curtain / "build/curtain-ci.html").read_text()
    assert "the curtain becomes narrower" in text and f"{soft['width'] * 1e3:.3f}" in text


def test_fig10_soft_beads_flow_faster_and_every_error_has_a_finite_uncertainty(curtain):
    table = pd.read_csv(curtain / "runs/ci/soft-errors.csv")
    ref = table[table["reference"]]
    assert len(ref) == 1 and ref["N"].iloc[0] == 50 and (table.loc[~table["reference"], "N"] == 15).all()
    assert (table["angle"] == 60).all() and sorted(table["k_n"]) == [125, 500, 2000, 2000]
    errors = [f"{q}_error" for q in ("mass_flow_rate", "v_mean", "beta")]
    assert (ref[errors].abs() < 1e-9).all().all()                            # the reference against itself
    runs = table[~table["reference"]]
    assert np.isfinite(runs[errors]).all().all()
    assert (runs[[e + "_se" for e in errors]] > 0).all().all() and np.isfinite(runs[[e + "_se" for e in errors]]).all().all()
    softest = runs.sort_values("k_n").iloc[0]
    # the paper's sign: the softest beads' m-dot and <v> exceed the reference's, by more than two standard errors
    assert softest["mass_flow_rate_error"] > 2 * softest["mass_flow_rate_error_se"]
    assert softest["v_mean_error"] > 2 * softest["v_mean_error_se"]
    assert (table["v_mean"] < 0).all() and ((table["beta"] > 0.05) & (table["beta"] < 0.74)).all()
    # the cost axis: the resolved reference is the dearest run, the softest the cheapest
    assert ref["run_seconds"].iloc[0] > runs["run_seconds"].max() and softest["run_seconds"] == runs["run_seconds"].min()
    text = (curtain / "build/curtain-ci.html").read_text()
    for paper in ("nearly double", "+38", "+27", "60 (softest)"):
        assert paper in text, paper
    assert f"{softest['mass_flow_rate_error']:+.1f} &plusmn; {softest['mass_flow_rate_error_se']:.1f}" in text


def test_fig11_scales_beta_by_the_measured_errors(curtain):
    from granval.comparison.soft import scaled_curtain
    s = stats_of(curtain)
    table = pd.read_csv(curtain / "runs/ci/soft-errors.csv")
    softest = table[~table["reference"]].sort_values("k_n").iloc[0]
    scaled = scaled_curtain(s, softest["beta_error"] / 100, softest["v_mean_error"] / 100)
    top = scaled["heights"][0]
    assert top["factor"] == pytest.approx(1 / (1 + softest["beta_error"] / 100), rel=0.02)
    text = (curtain / "build/curtain-ci.html").read_text()
    assert f"{100 * scaled['heights'][-1]['scaled_centre']:.1f}" in text and "21 &plusmn; 2 %" in text
