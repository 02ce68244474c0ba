"""Agreement metrics between two profiles: z scores, flow-rate ratio, verdicts against one set of thresholds."""
import numpy as np
import pandas as pd
import pytest

from granval.comparison.agreement import Thresholds, compare_profiles, flow_rate_ratio, z_scores
from granval.comparison.flow import FlowRate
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


def flow(rate, err):
    return FlowRate(rate=rate, err=err, mass=rate, duration=1.0, crossings=1)


def test_identical_profiles_agree_exactly():
    a = profile()
    result = compare_profiles(a, a.copy(), flow_a=flow(0.08, 0.001), flow_b=flow(0.08, 0.001))
    assert all(v == 0.0 for v in result.z_rms.values())
    assert result.all_passed
    assert result.flow_ratio == (pytest.approx(1.0), pytest.approx(np.sqrt(2) * 0.001 / 0.08))


def test_shifted_mean_is_measured_in_combined_standard_errors_and_fails():
    a = profile()
    b = a.copy()
    b["v_mean"] = a["v_mean"] + 10 * 2e-4                   # 10 errors of one run
    result = compare_profiles(a, b)
    np.testing.assert_allclose(result.z["z_v_mean"], -10 / np.sqrt(2))
    assert result.z_rms["v_mean"] == pytest.approx(10 / np.sqrt(2))
    assert not result.passed["v_mean"] and not result.all_passed
    assert result.passed["u_mean"] and result.passed["v_std"] and result.passed["beta"]
    assert any("v_mean" in line and "FAIL" in line for line in result.summary())


def test_a_small_shift_passes_and_the_threshold_lives_in_one_place():
    a = profile()
    b = a.copy()
    b["u_std"] = a["u_std"] + 2 * 2e-4                      # z = sqrt(2) = 1.41 per bin
    assert compare_profiles(a, b).passed["u_std"]
    assert not compare_profiles(a, b, thresholds=Thresholds(fluctuation_z_rms=1.0)).passed["u_std"]


def test_masked_bins_are_left_out_and_too_few_common_bins_fail():
    a, b = profile(), profile(seed=1)
    a.loc[2:, "u_mean"] = np.nan
    result = compare_profiles(a, b)
    assert result.z["z_u_mean"].notna().sum() == 2
    assert not result.passed["u_mean"]                      # 2 < min_common_bins = 3


def test_profiles_on_different_bins_are_refused():
    a, b = profile(), profile()
    b["x"] = b["x"] * 1.1
    with pytest.raises(ValueError, match="different bins"):
        z_scores(a, b)


def test_flow_rate_ratio_and_its_error():
    ratio, err = flow_rate_ratio(flow(2.0, 0.1), flow(1.0, 0.05))
    assert ratio == pytest.approx(2.0) and err == pytest.approx(2.0 * np.hypot(0.05, 0.05))
    far = compare_profiles(profile(), profile(), flow_a=flow(0.09, 0.001), flow_b=flow(0.08, 0.001))
    assert not far.passed["mass_flow_rate"]
    near = compare_profiles(profile(), profile(), flow_a=flow(0.0802, 0.001), flow_b=flow(0.08, 0.001))
    assert near.passed["mass_flow_rate"]
