"""The curtain's and the soft-bead study's definitions on inputs of known form (comparison/curtain.py, soft.py):
width, shape, spread, error propagation, free-fall scaling, Fig. 6's heights, the frame rate of the velocities."""
import numpy as np
import pandas as pd
import pytest

from granval.comparison.curtain import GAUSSIAN_FWHM, full_width_half_maximum, shape_factor


def test_spread_error_propagation_and_free_fall_scaling_on_known_inputs():
    from granval.comparison.curtain import spread
    from granval.comparison.soft import free_fall_scale, percent_errors
    x = np.linspace(-5e-3, 5e-3, 201)
    sigma, err = spread(x, 0.4 * np.exp(-0.5 * (x / 0.8e-3) ** 2), np.full_like(x, 1e-3))
    assert sigma == pytest.approx(0.8e-3, rel=1e-3) and 0 < err < 0.05 * sigma
    assert np.isnan(spread(x, 0 * x, 0 * x)).all()
    run = {"exit": {q: dict(value=v, se=0.1 * abs(v)) for q, v in (("mass_flow_rate", 2.0), ("v_mean", -1.27),
                                                                      ("beta", 0.69))}}
    ref = {"exit": {q: dict(value=v, se=0.0) for q, v in (("mass_flow_rate", 1.0), ("v_mean", -1.0), ("beta", 0.5))}}
    e = percent_errors(run, ref)
    assert e["mass_flow_rate"] == pytest.approx((100.0, 20.0)) and e["v_mean"][0] == pytest.approx(27.0)
    assert e["beta"] == pytest.approx((38.0, 13.8))
    # the paper's 38 % and 27 %: 1/1.38 at the exit, the m-dot error 1/(1.38 * 1.27) far below
    assert free_fall_scale(0.0, 0.2, 0.38, 0.27) == pytest.approx(1 / 1.38)
    assert free_fall_scale(1e6, 0.2, 0.38, 0.27) == pytest.approx(1 / (1.38 * 1.27), rel=1e-6)
    assert 0.43 * free_fall_scale(0.0381, 0.1, 0.38, 0.27) == pytest.approx(0.245, abs=0.01)


def test_width_and_shape_of_a_gaussian_and_a_top_hat():
    x = np.linspace(-5e-3, 5e-3, 401)
    sigma = 0.8e-3
    gauss = 0.4 * np.exp(-0.5 * (x / sigma) ** 2)
    assert full_width_half_maximum(x, gauss) == pytest.approx(GAUSSIAN_FWHM * sigma, rel=1e-3)
    assert shape_factor(x, gauss) == pytest.approx(1.0, abs=0.01)
    hat = np.where(np.abs(x) < 2e-3, 0.6, 0.0)
    assert full_width_half_maximum(x, hat) == pytest.approx(4e-3, rel=0.01)
    assert shape_factor(x, hat) == pytest.approx(1.47, abs=0.02)
    assert np.isnan(full_width_half_maximum(x, 0 * x))


def rows_down_to(depth, height=1.155e-3):
    """A grid's rows (top first) from the slit y = 0 down to -depth, 10 D high, the lowest cut."""
    edges = np.maximum(-height * np.arange(int(np.ceil(depth / height - 1e-9)) + 1), -depth)
    return pd.DataFrame(dict(iy=np.arange(len(edges) - 1)[::-1], y_hi=edges[:-1], y_lo=edges[1:],
                             y=0.5 * (edges[:-1] + edges[1:])))


def test_fig6_heights_are_the_papers_where_the_domain_holds_them():
    from granval.comparison.curtain import MAX_HEIGHTS, heights_of
    paper, source = heights_of(rows_down_to(0.0762), 0.0)
    assert source == "paper"
    assert [h["paper_y"] for h in paper] == [0.0, -0.0193, -0.0381, -0.0572, -0.0762]
    assert all(r["y"] - 0.6e-3 <= r["paper_y"] <= r["y"] + 0.6e-3 for r in paper)   # each its own row
    quick, source = heights_of(rows_down_to(0.020), 0.0)            # the quick preset: 20 mm below the slit
    assert source == "rows" and len(quick) <= MAX_HEIGHTS + 2
    assert [h["paper_y"] for h in quick if h["paper_y"] is not None] == [0.0, -0.0193]
    assert quick[0]["y"] > -1.2e-3 and quick[-1]["y"] < -19e-3       # from just below the slit to the bottom


def test_velocities_at_30_fps_where_the_run_is_long_enough_else_every_stored_frame():
    from types import SimpleNamespace

    from granval.comparison.curtain import MIN_PAIRS, frame_rate_for
    paper_like = SimpleNamespace(time=np.arange(301) / 300.0)       # 1 s at 300 frames/s (scenes/curtain.toml)
    assert frame_rate_for(paper_like, 0.2) == 30.0
    ci_like = SimpleNamespace(time=np.arange(41) * 1e-3)             # the ci preset: 0.04 s at 1000 frames/s
    assert frame_rate_for(ci_like, 0.0) == pytest.approx(1000.0)
    short = SimpleNamespace(time=np.arange(301) / 300.0)
    assert frame_rate_for(short, 1.0 - (MIN_PAIRS - 1) / 30.0) == pytest.approx(300.0)
