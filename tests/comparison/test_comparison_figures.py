"""Velocity-profile figures (Figs. 3-4, 12-14 style) are written, readable, and draw the experimental overlay."""
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import pytest

from granval.comparison.figures import profile_figure, read_experiment
from granval.comparison.profiles import COLUMNS


def profile(seed=0, bins=8):
    """A plausible channel profile with its errors."""
    rng = np.random.default_rng(seed)
    x = np.linspace(-0.021875, 0.021875, bins)
    table = pd.DataFrame({c: np.zeros(bins) for c in COLUMNS})
    table["ix"], table["iy"], table["x"], table["x_over_W"] = np.arange(bins), 0, x, x / 0.025
    table["n"] = 1000
    for q, value in dict(u_mean=0.0, v_mean=-0.1, u_std=0.005, v_std=0.01, beta=0.55).items():
        table[q] = value + 1e-3 * rng.normal(size=bins)
        table[f"{q}_err"] = 2e-4
    return table


def count_errorbars(ax):
    return len(ax.containers)


def test_profile_figure_has_both_panels_one_series_per_run_and_component(tmp_path):
    out = tmp_path / "fig" / "profiles.png"
    fig = profile_figure({"numba": profile(0), "LIGGGHTS": profile(1)}, out=out, title="smooth channel")
    assert out.exists() and out.stat().st_size > 10_000
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    mean_ax, fluct_ax = fig.axes[:2]
    assert mean_ax.get_xlabel() == "x / W" and "(mm/s)" in mean_ax.get_ylabel() and "(mm/s)" in fluct_ax.get_ylabel()
    assert count_errorbars(mean_ax) == 4 and count_errorbars(fluct_ax) == 4       # 2 runs x (u, v)
    # drawn in mm/s: numba's <v> (its second series, after <u>) is 1000 x the profile's m/s
    v_line = mean_ax.containers[1].lines[0]
    np.testing.assert_allclose(v_line.get_ydata(), 1e3 * profile(0)["v_mean"].to_numpy())
    [legend] = fig.legends   # one for both panels: a marker per run, a colour per component
    labels = [t.get_text() for t in legend.get_texts()]
    assert labels[:2] == ["numba", "LIGGGHTS"] and len(labels) == 4
    plt.close(fig)


def test_half_channel_experiment_is_mirrored_with_the_papers_error_bars(tmp_path):
    csv = tmp_path / "natarajan.csv"
    pd.DataFrame(dict(x_over_W=[0.1, 0.5, 0.9, 0.1, 0.5, 0.9, 0.5, 0.5],
                      quantity=["v_mean"] * 3 + ["v_std"] * 3 + ["u_std", "u_mean"],
                      value=[-0.1, -0.1, -0.09, 0.02, 0.021, 0.025, 0.01, 0.0])).to_csv(csv, index=False)
    data = read_experiment(csv)
    np.testing.assert_allclose(data.loc[data.quantity == "v_std", "error"], [0.04 * 0.02, 0.04 * 0.021, 0.04 * 0.025])
    assert data.loc[data.quantity == "u_std", "error"].item() == pytest.approx(0.07 * 0.01)
    assert data.loc[data.quantity == "u_mean", "error"].item() == 0.0

    out = tmp_path / "with_experiment.png"
    fig = profile_figure({"numba": profile(0)}, experiment=csv, out=out)
    assert out.stat().st_size > 10_000
    mean_ax, fluct_ax = fig.axes[:2]
    assert count_errorbars(mean_ax) == 4 and count_errorbars(fluct_ax) == 4       # 1 run x 2 + experiment x 2
    [v_std_exp] = [c for c in fluct_ax.containers if "v'" in c.get_label() and "Natarajan" in c.get_label()]
    x = v_std_exp.lines[0].get_xdata()
    np.testing.assert_allclose(sorted(x), [-0.9, -0.5, -0.1, 0.1, 0.5, 0.9])      # mirrored about x/W = 0
    assert any("Natarajan" in t.get_text() for t in fig.legends[0].get_texts())
    plt.close(fig)


def test_experiment_csv_with_wrong_columns_is_refused(tmp_path):
    csv = tmp_path / "bad.csv"
    pd.DataFrame(dict(x=[0.1], value=[1.0])).to_csv(csv, index=False)
    with pytest.raises(ValueError, match="x_over_W"):
        read_experiment(csv)


def verdict_rows(values):
    """agreement.csv rows of differences (difference, ci_low, ci_high) in units of a margin of 1 mm/s."""
    return pd.DataFrame([dict(case="channel_smooth", pair=f"pair{k}", kind="model", quantity="v_mean", difference=d,
                              ci_low=lo, ci_high=hi, margin=1e-3, verdict=v)
                         for k, (d, lo, hi, v) in enumerate(values)])


def test_the_verdict_figure_marks_every_row_beyond_its_axis_with_its_value(tmp_path):
    from granval.comparison.figures import clipped_label, verdict_figure
    table = verdict_rows([(0.2e-3, -0.5e-3, 0.9e-3, "equivalent"), (12.3e-3, 8.1e-3, 16.5e-3, "different"),
                          (-2e-3, -6.2e-3, 2.2e-3, "inconclusive"), (3e-3, 2.5e-3, 3.5e-3, "inconclusive")])
    out = tmp_path / "verdicts.png"
    fig = verdict_figure(table, out=out, limit=4.0)
    assert out.stat().st_size > 5_000
    [ax] = fig.axes
    texts = [t.get_text() for t in ax.texts if type(t).__name__ == "Text"]
    # two rows reach beyond +-4 margins: each is written at the edge with its difference and interval, arrowed
    assert texts == ["\u2192 " + clipped_label(12.3, 8.1, 16.5), "\u2190 " + clipped_label(-2.0, -6.2, 2.2)]
    assert "+12.3 [+8.1, +16.5]" in texts[0]
    arrows = [t for t in ax.texts if type(t).__name__ == "Annotation"]
    assert len(arrows) == 3                      # 8.1 and 16.5 past +4 on one row, -6.2 past -4 on the other
    lo, hi = ax.get_xlim()
    for line in ax.lines:                        # every drawn bar and point stays on the axis
        x = np.asarray(line.get_xdata(), float)
        assert not len(x) or (x.min() >= lo and x.max() <= hi)
    plt.close(fig)


def test_figs_13_14_hold_the_papers_two_series_and_the_appendix_every_model():
    from test_comparison_claims import matrix_runs
    from granval.reports.pipeline import matrix_profiles
    rng = np.random.default_rng(3)
    tags = {}
    for (_, _, tag), s in matrix_runs(rng, "channel_smooth"):
        tags.setdefault(tag, []).append(s)
    paper = matrix_profiles(tags, paper_only=True)
    assert len(paper) == 2
    first, second = paper
    assert first.startswith("Numba, static") and second.startswith("LIGGGHTS") and "3 repl. pooled" in first
    assert len(matrix_profiles(tags, paper_only=False)) == 4
    assert paper[first]["v_mean_err"].notna().sum() > 0            # pooled errors for the error bars
    with pytest.raises(ValueError, match="paper's pair"):
        matrix_profiles({"numba-history": tags["numba-history"]}, paper_only=True)
