"""The curtain report's Fig. 10-11 section on a synthetic ladder (reports/curtain.py): the findings say where the
measured errors disagree with the paper's, the two models' resolution side by side, Fig. 11 from the measured
errors with the paper's own 38 % / 27 % beside it, labelled."""
from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from granval.reports.curtain import resolution_table, scaled_section, soft_findings, soft_section
from granval.reports.pipeline import read_soft_table, soft_table, softest

from test_soft_ladder import exit_run


@pytest.fixture()
def table(tmp_path):
    """The quick ladder's shape: both models' references, N = 15 at two k_n, LIGGGHTS at the softest."""
    ref = exit_run("numba-static-kn1e5-N50", 1)
    runs = [exit_run("numba-static-kn1e5-N50", 2), exit_run("numba-history-kn1e5-N50", 1, 1.05),
            exit_run("numba-history-kn1e5-N50", 2, 1.05)]
    for k in (1, 2):
        runs += [exit_run("numba-static-kn1e5-N15", k, 1.08, k_n=1e5, n=15),
                 exit_run("numba-history-kn1e5-N15", k, 1.05 * 1.01, k_n=1e5, n=15),
                 exit_run("numba-static-kn2e3-N15", k, 1.15, k_n=2e3, n=15),
                 exit_run("numba-history-kn2e3-N15", k, 1.05 * 1.12, k_n=2e3, n=15),
                 exit_run("liggghts-history-kn2e3-N15", k, 1.05 * 1.13, k_n=2e3, n=15),
                 exit_run("numba-history-liggghtslaw-kn2e3-N15", k, 1.05 * 1.14, k_n=2e3, n=15)]
    path = tmp_path / "soft-errors.csv"
    soft_table(ref, runs).to_csv(path, index=False)
    return read_soft_table(path)


def test_the_findings_say_where_the_measured_errors_disagree_with_the_papers(table):
    text = soft_findings(table)
    # the softest static run: +15 % each, against the paper's +100 %, +27 %, +38 %: all three below the paper's
    assert "m-dot +15.0 %" in text and text.count("is below the paper's") == 3
    assert "exit &beta; of the softest run is 57.5 %" in text and "paper's 60 %" in text
    assert "LIGGGHTS' history model at k<sub>n</sub> = 2000 N/m" in text and "+13.0" in text and "+12.0" in text
    assert "Numba with LIGGGHTS' law (one law, two codes) at the same point: +14.0" in text
    assert "2 replicas per setting" in text
    assert "the static model's m-dot is off by +8.0 &plusmn;" in text and "the history model's by +1.0 &plusmn;" in text
    assert "the static model's first-order discretisation of Eq. 16 carries the larger resolution error" in text
    # the same errors for both models: no larger one is named
    same = table.copy()
    same.loc[same["tag"] == "numba-history-kn1e5-N15", "mass_flow_rate_error"] = 8.0
    assert "do not differ beyond their noise" in soft_findings(same)
    assert "at least 36 cm above the slit in every frame of every run" in text and "above the paper's critical height" in text


def test_the_two_models_resolution_is_shown_side_by_side(table):
    text = resolution_table(table)
    # at k_n = 1e5, N = 15: static +8 %, history +1 %: 7 points of the difference are the static model's time step
    assert "m-dot is off by +8.0 % with the static model" in text and "+1.0 % with the history model" in text
    assert "+7.0 points" in text
    assert text.count("<tr>") >= 3     # the header and both k_n


def test_the_table_keeps_the_papers_row_and_one_row_per_setting(table):
    assert softest(table)["tag"] == "numba-static-kn2e3-N15"
    text = soft_section(table)
    for paper in ("nearly double", "+38", "+27", "60 (softest)"):
        assert paper in text
    assert "Numba, history" in text and "LIGGGHTS, history" in text and "90 % from the replicas" in text
    s = softest(table)
    assert f"{s['mass_flow_rate_error']:+.1f} &plusmn; {s['mass_flow_rate_error_se']:.1f}" in text


def curtain_stats():
    ys = [0.0, -0.02, -0.04]
    return dict(setting=dict(slit_y=0.0), heights=[dict(iy=i, paper_y=y) for i, y in enumerate(ys)],
                rows=dict(iy=[0, 1, 2], y=ys, v_mean=[-0.3, -0.7, -0.95], beta_centre=[0.6, 0.45, 0.4]))


def test_fig11_is_computed_from_the_measured_errors_and_the_papers_are_labelled(table):
    from granval.comparison.soft import free_fall_scale
    text = scaled_section(curtain_stats(), table)
    measured = 100 * 0.43 * float(free_fall_scale(0.0381, 0.3, 0.15, 0.15))
    papers = 100 * 0.43 * float(free_fall_scale(0.0381, 0.3, 0.38, 0.27))
    assert f"becomes <b>{measured:.1f} %</b>" in text and f"it becomes {papers:.1f} %" in text
    assert "the paper's, not measured here" in text
    # +15 % errors leave 43 % far above 21 +- 2 %: the text says the measurements do not support the conclusion
    assert measured > 23 and "do not support the paper's conclusion" in text
    assert "21 &plusmn; 2 %" in text


def test_fig10_draws_each_model_and_leaves_the_other_references_out(table, tmp_path):
    import matplotlib
    matplotlib.use("Agg")
    from granval.comparison.curtain_figures import soft_figure
    fig = soft_figure(table, out=tmp_path / "fig10.png")
    ax = fig.axes[0]
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert any("numba history" in t for t in labels) and any("liggghts history" in t for t in labels)
    # 3 quantities x 4 models; none at the history reference's k_n = 1e5 with N = 50 (its error is 0 by definition)
    lines = [c for c in ax.containers]
    assert len(lines) == 12
    assert (tmp_path / "fig10.png").stat().st_size > 0
