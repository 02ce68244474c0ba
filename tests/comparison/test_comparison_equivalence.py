"""Equivalence verdicts and their noise: Flyvbjerg-Petersen errors that cover, replicas pooled honestly, verdict
words that mean what they say (`different`: wholly beyond the margin), verdicts that can fail (a known-different
pair is `different`), and a measured false-alarm rate for equal cases."""
import numpy as np
import pytest
from scipy import stats

from granval.comparison.blocks import blocking
from granval.comparison.equivalence import (MARGINS, Estimate, judge, margin_of, more_data, nonzero, pooled,
                                            replica_estimate, verdict_of)


def ar1(rng, n, phi, mean=0.0):
    e = rng.normal(size=n + 200)
    x = np.empty(n + 200)
    x[0] = e[0]
    for k in range(1, n + 200):
        x[k] = phi * x[k - 1] + e[k]
    return mean + x[200:]


def mean_of(series):
    return blocking({"s": series, "c": np.ones(len(series))}, lambda d: d["s"] / d["c"])


@pytest.mark.parametrize("phi", [0.0, 0.5, 0.8])
def test_blocking_intervals_cover_at_their_level_on_correlated_series(phi):
    rng = np.random.default_rng(7)
    hits, plateaus = [], []
    for _ in range(300):
        b = mean_of(ar1(rng, 400, phi))
        hits.append(abs(b.value) < stats.t.ppf(0.95, b.dof) * b.se)
        plateaus.append(b.plateau)
    assert 0.82 <= np.mean(hits) <= 0.97, f"90 % intervals covered {np.mean(hits):.0%}"
    assert np.mean(plateaus) > 0.5


def test_blocking_reports_the_effective_sample_count_and_a_missing_plateau():
    rng = np.random.default_rng(3)
    white = mean_of(ar1(rng, 1000, 0.0))
    slow = mean_of(ar1(rng, 1000, 0.95))
    assert 600 < white.n_eff <= 1200
    assert slow.n_eff < 0.1 * 1000                    # correlation time ~ 39 samples
    short = mean_of(ar1(rng, 40, 0.97))               # far shorter than its correlation time
    assert not short.plateau
    tiny = mean_of(np.arange(5.0))                    # too short for two levels: single samples, no plateau
    assert not tiny.plateau and tiny.dof == 4 and tiny.block_length == 1
    with pytest.raises(ValueError, match="too few"):
        mean_of(np.ones(1))


def test_verdict_rules():
    assert verdict_of(-0.5, 0.5, 1.0) == "equivalent"
    assert verdict_of(1.2, 1.5, 1.0) == "different"       # wholly beyond the margin
    assert verdict_of(-1.5, -1.1, 1.0) == "different"
    assert verdict_of(0.2, 1.5, 1.0) == "inconclusive"    # excludes 0 but straddles the margin: not `different`
    assert nonzero(0.2, 1.5) and not nonzero(-0.5, 1.5)
    assert verdict_of(0.2, 0.9, 1.0) == "equivalent"      # a real but small difference: inside the margin
    assert nonzero(0.2, 0.9)                              # ... and nonzero: "real but negligible"
    assert verdict_of(-0.5, 1.5, 1.0) == "inconclusive"
    assert verdict_of(np.nan, 1.0, 1.0) == "inconclusive"
    assert verdict_of(0.95, 1.5, 0.9, margin_high=1.0) == "inconclusive"   # beyond the low end, not the high end
    assert more_data(0.0, -2.0, 2.0, 1.0) == pytest.approx(4.0)    # half-width 2 must shrink to 1
    assert more_data(1.5, 0.5, 2.5, 1.0) == pytest.approx(4.0)     # must clear the margin, 0.5 away
    assert more_data(0.0, -0.5, 0.5, 1.0) == 1.0


def test_pooled_uses_the_replica_scatter_when_beds_differ_beyond_their_errors():
    same = pooled([1.0, 1.001, 0.999], [0.01, 0.01, 0.01], [20, 20, 20])
    assert same.source == "within" and same.se == pytest.approx(0.01 / np.sqrt(3))
    beds = pooled([1.0, 1.2, 0.8], [0.01, 0.01, 0.01], [20, 20, 20])
    # a scalar: the within-run variance scaled by chi2 / dof is the between-replica variance of the mean, and its
    # dof those of the scatter (2) combined with the within-run ones (60): 1 / (1/2 + 1/60)
    assert beds.source == "between" and beds.se == pytest.approx(0.2 / np.sqrt(3))
    assert beds.dof == pytest.approx(1 / (1 / 2 + 1 / 60))
    one = replica_estimate([1.0, 1.2, 0.8], [0.01, 0.01, 0.01], [20, 20, 20], 1)
    assert one.value == pytest.approx(1.2) and one.se == pytest.approx(0.2)     # one replica: the per-replica scatter
    calm = replica_estimate([1.0, 1.001, 0.999], [0.01, 0.01, 0.01], [20, 20, 20], 0)
    assert calm.source == "within" and calm.se == pytest.approx(0.01) and calm.dof == 20


def test_pooled_tests_a_profile_as_a_whole_not_bin_by_bin():
    """Three replicas with no bed-to-bed variation: a per-bin chi-square test would fire in about a tenth of the
    bins by chance and leave them 2 dof; the one test over the profile keeps every bin's within-run dof."""
    rng = np.random.default_rng(9)
    calm = [pooled(0.01 * rng.normal(size=(3, 40)), np.full((3, 40), 0.01), np.full((3, 40), 20)) for _ in range(400)]
    assert np.mean([e.source == "within" for e in calm]) >= 0.86        # the test's 10 %, and its scatter
    assert all(np.all(e.dof > 30) for e in calm if e.source == "within")
    shifted = 0.01 * rng.normal(size=(3, 40)) + np.array([[0.0], [0.05], [-0.05]])   # whole beds apart
    beds = pooled(shifted, np.full((3, 40), 0.01), np.full((3, 40), 20))
    assert beds.source == "between" and np.all(beds.se > 0.02) and np.all(beds.dof > 20)


def profile_replicas(rng, shift=0.0, replicas=3, bins=12, noise=0.004):
    """Replica estimates of a <v> profile (plug speed 0.1 m/s) with per-bin noise of `noise` m/s."""
    values = -0.1 + shift + noise * rng.normal(size=(replicas, bins))
    return pooled(values, np.full((replicas, bins), noise), np.full((replicas, bins), 15))


def test_a_known_different_pair_is_different_and_equal_pairs_rarely_are():
    rng = np.random.default_rng(11)
    x = np.linspace(-0.9, 0.9, 12)
    base = profile_replicas(rng)
    shifted = judge("v_mean", profile_replicas(rng, shift=0.02), base, x)    # 20 % of the plug speed
    assert shifted.verdict == "different" and shifted.difference > 0.01 and shifted.nonzero
    assert shifted.ci_low > shifted.margin and shifted.level == pytest.approx(1 - 0.10 / 12)   # the deciding one
    assert shifted.margin == pytest.approx(MARGINS["v_mean"].fraction * 0.1, rel=0.05)
    verdicts = [judge("v_mean", profile_replicas(rng), profile_replicas(rng), x).verdict for _ in range(300)]
    false_alarms = verdicts.count("different") / len(verdicts)
    assert false_alarms <= 0.01, f"false-alarm rate {false_alarms:.1%} over equal pairs"   # beyond the margin: rare
    near = [judge("v_mean", profile_replicas(rng), profile_replicas(rng), x, margin=0.0) for _ in range(300)]
    wrong = sum(j.nonzero for j in near) / len(near)     # with no margin, `nonzero` is the familywise test
    assert wrong <= 0.10, f"nonzero rate {wrong:.1%} over equal pairs at the family level"
    precise = [judge("v_mean", profile_replicas(rng, noise=0.001), profile_replicas(rng, noise=0.001), x).verdict
               for _ in range(50)]
    assert precise.count("equivalent") >= 45          # enough data: equal cases are shown equivalent


def test_noisy_pairs_are_inconclusive_not_equivalent():
    rng = np.random.default_rng(5)
    x = np.linspace(-0.9, 0.9, 12)
    noisy = judge("v_mean", profile_replicas(rng, noise=0.05), profile_replicas(rng, noise=0.05), x)
    assert noisy.verdict == "inconclusive" and noisy.more_data > 1.0


def test_scalar_flow_rate_margin_is_relative_to_the_reference():
    verdict = judge("mass_flow_rate", Estimate(1.02, 0.002, 30), Estimate(1.0, 0.002, 30))
    assert verdict.verdict == "equivalent" and verdict.margin == pytest.approx(0.05)
    assert judge("mass_flow_rate", Estimate(1.2, 0.002, 30), Estimate(1.0, 0.002, 30)).verdict == "different"


def test_the_u_mean_margin_is_a_share_of_the_plug_speed_not_of_u_itself():
    """In a plug <u> is about zero, so a margin relative to <u> would be about zero too and any difference would
    read `different` (the flow report's first rows had <u> margins of 1e-6 m/s in a 0.09 m/s plug). The margin is
    5 % of the reference's plug speed, mean |<v>|, as docs/appendix-a-verdicts.md states."""
    from granval.comparison.agreement import compare_cases
    rng = np.random.default_rng(3)
    bins = 12
    x = np.linspace(-0.9, 0.9, bins)

    def run(u_shift):
        estimate = lambda value, se: dict(value=list(value), se=[se] * bins, dof=[15] * bins, plateau=[True] * bins)
        return {"estimates": {"x_over_W": list(x), "v_mean": estimate(-0.1 + 0.001 * rng.normal(size=bins), 0.001),
                              "u_mean": estimate(u_shift + 1e-5 * rng.normal(size=bins), 1e-4)}}
    same = {j.quantity: j for j in compare_cases([run(0.0) for _ in range(3)], [run(0.0) for _ in range(3)])}
    assert same["u_mean"].margin == pytest.approx(0.05 * 0.1, rel=0.05)
    assert same["u_mean"].verdict == "equivalent"
    apart = {j.quantity: j for j in compare_cases([run(0.02) for _ in range(3)], [run(0.0) for _ in range(3)])}
    assert apart["u_mean"].verdict == "different"  # 0.02 m/s of cross flow: 4 margins
    with pytest.raises(ValueError, match="plug speed"):
        margin_of("u_mean", Estimate(np.zeros(bins), np.ones(bins), np.full(bins, 15.0)))
