"""Block-averaging uncertainty of time averages."""
import numpy as np
import pytest

from granval.comparison.blocks import block_index, standard_error_of_blocks


def block_average(series, n_blocks):
    """Time average of a series (samples along axis 0) and its error from n_blocks fixed blocks."""
    series = np.asarray(series, float)
    blocks = block_index(len(series), n_blocks)
    means = np.array([series[blocks == b].mean(axis=0) for b in range(n_blocks)])
    return series.mean(axis=0), standard_error_of_blocks(means)


def test_white_noise_error_is_sigma_over_root_n():
    sigma, n = 2.0, 20000
    ratios = []
    for seed in range(20):
        mean, err = block_average(np.random.default_rng(seed).normal(5.0, sigma, n), n_blocks=40)
        assert abs(mean - 5.0) < 5 * sigma / np.sqrt(n)
        ratios.append(err / (sigma / np.sqrt(n)))
    # each estimate scatters by 1/sqrt(2 * 39) = 11 %; the mean of 20 by 2.5 %
    assert np.mean(ratios) == pytest.approx(1.0, abs=0.08)


def test_correlated_noise_error_includes_the_correlation_time():
    phi, sigma, n = 0.9, 1.0, 200000
    rng = np.random.default_rng(3)
    noise = rng.normal(0.0, sigma, n)
    x = np.empty(n)
    x[0] = noise[0]
    for k in range(1, n):                           # AR(1): correlation time (1 + phi)/(1 - phi) = 19 samples
        x[k] = phi * x[k - 1] + noise[k]
    _, err = block_average(x, n_blocks=20)
    sd = sigma / np.sqrt(1 - phi ** 2)
    naive = sd / np.sqrt(n)
    assert err == pytest.approx(naive * np.sqrt((1 + phi) / (1 - phi)), rel=0.35)
    assert err > 2.5 * naive                        # sigma/sqrt(N) would badly underestimate it


def test_blocks_are_contiguous_and_near_equal():
    b = block_index(23, 5)
    assert sorted(np.bincount(b)) == [4, 4, 5, 5, 5]
    assert np.all(np.diff(b) >= 0)
    with pytest.raises(ValueError, match="blocks"):
        block_index(3, 10)


def test_standard_error_ignores_empty_blocks_and_needs_two():
    err = standard_error_of_blocks(np.array([[1.0, 1.0], [3.0, np.nan], [np.nan, np.nan]]))
    assert err[0] == pytest.approx(np.std([1.0, 3.0], ddof=1) / np.sqrt(2))
    assert np.isnan(err[1])
