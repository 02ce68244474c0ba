"""Verdicts as equivalence tests (two one-sided tests, read as a confidence interval against a margin).

For two cases A and B and one quantity, the difference d = A - B has a 90 % confidence interval from the
t-distribution with the degrees of freedom actually available (Welch-Satterthwaite for the two sides). With a
margin m fixed in advance (`MARGINS`, never tuned on the runs it judges):
  equivalent    the interval lies inside [-m, +m]
  different     the interval excludes 0 and reaches beyond the margin
  inconclusive  neither: more replicas or flow time are needed (`more_data` says about how much)
A 90 % interval inside +-m is the TOST equivalence test at the 5 % level.

Profiles (one value per 1.5 D bin) are judged bin by bin: `equivalent` needs every bin equivalent (an
intersection-union test: no multiplicity correction is needed), `different` needs one bin whose interval at the
Bonferroni level 1 - 0.10 / bins excludes 0 and reaches beyond the margin (so a profile of many bins does not cry
wolf more often than a scalar). The row reported is the deciding bin: the most different one, or the one whose
interval reaches furthest.

Noise of one case (`pooled`): R independent replicas (beds settled from different sample seeds), each with its
Flyvbjerg-Petersen error. Two estimates of the variance of the replica mean are available, the within-run errors
(sum of se^2 / R^2, Welch-Satterthwaite dof) and the scatter between the replicas (var / R, R - 1 dof). Where the
replica means scatter more than their own errors allow (chi-square test at 10 %), the between-replica variance is
used with its R - 1 dof, so a bed-to-bed variation that the within-run blocks cannot see widens the interval.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import stats

LEVEL = 0.90                 # two-sided confidence of the reported intervals
FAMILY_ALPHA = 0.10          # familywise error of a `different` call over a profile's bins
VERDICTS = ("equivalent", "different", "inconclusive")


@dataclass(frozen=True)
class Margin:
    """An equivalence margin: relative to the reference's value in the same bin (`per_bin`), or to the reference's
    plug speed (mean |<v>| over its bins) for the mean velocities, whose own value may be near zero."""
    fraction: float
    scale: str               # "value" (the quantity itself, per bin) or "plug_speed"
    source: str


# The one place the margins live. Fixed before any run of this harness was judged by them.
MARGINS = {
    "mass_flow_rate": Margin(0.05, "value", "the paper's own accuracy standard: N = 15 chosen because its error is "
                             "'less than 5 % for all relevant quantities' (Section 4.2); a smaller m-dot difference "
                             "is within what the paper treats as numerical error"),
    "v_mean": Margin(0.05, "plug_speed", "the same 5 % standard, of the plug speed (mean |<v>| across the window)"),
    "u_mean": Margin(0.05, "plug_speed", "5 % of the plug speed: half the 0.1 |<v>| the plug-flow criterion allows "
                     "for <u>"),
    "v_fluct": Margin(0.04, "value", "the experiment's own 4 % uncertainty of the streamwise fluctuation "
                      "(Natarajan et al. 1995, quoted with Fig. 3)"),
    "u_fluct": Margin(0.07, "value", "the experiment's own 7 % uncertainty of the transverse fluctuation "
                      "(Natarajan et al. 1995, quoted with Fig. 3)"),
    "beta": Margin(0.05, "value", "the paper's 5 % standard for all relevant quantities (Section 4.2)"),
}


@dataclass(frozen=True)
class Estimate:
    """A case's value of one quantity (arrays over bins, or scalars) with its standard error and dof."""
    value: np.ndarray
    se: np.ndarray
    dof: np.ndarray
    replicas: int = 1
    source: str = "within"      # which variance was used: "within" (blocks) or "between" (replicas)


def pooled(values, ses, dofs) -> Estimate:
    """The mean of R independent replicas (along the first axis: one value, or one profile, per replica)."""
    values, ses, dofs = (np.asarray(a, float).reshape((-1,) + np.shape(values)[1:]) for a in (values, ses, dofs))
    r = len(values)
    mean = values.mean(axis=0)
    v_within = (ses ** 2).sum(axis=0) / r ** 2
    with np.errstate(invalid="ignore", divide="ignore"):
        dof_within = v_within ** 2 / ((ses ** 2 / r ** 2) ** 2 / dofs).sum(axis=0)
    if r < 2:
        return Estimate(mean, np.sqrt(v_within), dof_within, 1, "within")
    v_between = values.var(axis=0, ddof=1) / r
    # the between-replica scatter replaces the within-run errors where the replicas disagree beyond them (a
    # chi-square test of the replica means against their own errors at the 10 % level): a bed-to-bed variation
    # the blocks cannot see; otherwise the within-run errors, with their many more dof, stand
    with np.errstate(invalid="ignore", divide="ignore"):
        chi2 = (((values - mean) / ses) ** 2).sum(axis=0)
    use_between = (chi2 > stats.chi2.ppf(0.90, r - 1)) & (v_between > v_within)
    var = np.where(use_between, v_between, v_within)
    dof = np.where(use_between, r - 1.0, dof_within)
    source = "between" if np.all(use_between | ~np.isfinite(var)) else ("within" if not np.any(use_between)
                                                                          else "mixed")
    return Estimate(mean, np.sqrt(var), dof, r, source)


def difference(a: Estimate, b: Estimate, level: float = LEVEL):
    """d = a - b, its interval (lo, hi) at `level` and the Welch-Satterthwaite dof (arrays like the estimates)."""
    d = np.asarray(a.value, float) - np.asarray(b.value, float)
    va, vb = np.asarray(a.se, float) ** 2, np.asarray(b.se, float) ** 2
    with np.errstate(invalid="ignore", divide="ignore"):
        dof = (va + vb) ** 2 / (va ** 2 / a.dof + vb ** 2 / b.dof)
        dof = np.where((va + vb) == 0, np.inf, dof)
        half = stats.t.ppf(0.5 + level / 2, dof) * np.sqrt(va + vb)
    return d, d - half, d + half, dof


def verdict_of(lo: float, hi: float, margin: float) -> str:
    """equivalent / different / inconclusive for one interval against +-margin."""
    if not (np.isfinite(lo) and np.isfinite(hi) and np.isfinite(margin)):
        return "inconclusive"
    if -margin <= lo and hi <= margin:
        return "equivalent"
    if (lo > 0 or hi < 0) and (hi > margin or lo < -margin):
        return "different"
    return "inconclusive"


def more_data(d: float, lo: float, hi: float, margin: float) -> float:
    """About how many times the replicas (or the flow time) must grow for an undecided interval to decide, the
    interval shrinking as 1/sqrt(data): to fit inside the margin where |d| < margin, to clear zero where not."""
    if verdict_of(lo, hi, margin) != "inconclusive":
        return 1.0
    half = 0.5 * (hi - lo)
    room = margin - abs(d) if abs(d) < margin else abs(d)
    return float((half / room) ** 2) if room > 0 else float("inf")


def margin_of(quantity: str, reference: Estimate, v_mean: Estimate | None = None) -> np.ndarray:
    """The margin (absolute, per bin) of `quantity` against the reference case: a fraction of its value per bin, or
    of its plug speed, mean |<v>| over the bins of `v_mean`, the reference's <v> (for `v_mean` itself, `reference`).
    <u> has no plug speed of its own (it is about zero in a plug), so its margin needs the reference's <v>."""
    m = MARGINS[quantity]
    value = np.abs(np.asarray(reference.value, float))
    if m.scale == "plug_speed":
        if v_mean is None and quantity != "v_mean":
            raise ValueError(f"the {quantity} margin is {m.fraction:g} of the reference's plug speed: pass its "
                             "v_mean estimate")
        speed = np.abs(np.asarray((reference if v_mean is None else v_mean).value, float))
        return np.full(value.shape, m.fraction * np.nanmean(speed))
    return m.fraction * value


@dataclass(frozen=True)
class Judgement:
    """One row of agreement.csv: the deciding bin's difference, interval and margin, and the verdict."""
    quantity: str
    difference: float
    ci_low: float
    ci_high: float
    margin: float
    verdict: str
    x_over_W: float
    bins: int
    dof: float
    more_data: float


def judge(quantity: str, a: Estimate, b: Estimate, x_over_w=None, margin=None, v_mean: Estimate | None = None
          ) -> Judgement:
    """The equivalence verdict of `quantity` between cases a and b (b the reference that scales the margin; its
    `v_mean` estimate gives the plug speed of the u_mean margin)."""
    margin = margin_of(quantity, b, v_mean) if margin is None else np.broadcast_to(margin, np.shape(b.value))
    d, lo, hi, dof = (np.atleast_1d(x) for x in difference(a, b))
    margin = np.atleast_1d(margin)
    x = np.atleast_1d(np.nan if x_over_w is None else np.asarray(x_over_w, float))
    x = np.broadcast_to(x, d.shape)
    ok = np.isfinite(d) & np.isfinite(lo) & np.isfinite(hi) & np.isfinite(margin)
    if not ok.any():
        return Judgement(quantity, np.nan, np.nan, np.nan, float(np.nanmax(margin)) if margin.size else np.nan,
                         "inconclusive", np.nan, 0, np.nan, np.inf)
    d, lo, hi, dof, margin, x = d[ok], lo[ok], hi[ok], dof[ok], margin[ok], x[ok]
    n = len(d)
    # `different` at the Bonferroni level over the bins
    strict = stats.t.ppf(1 - FAMILY_ALPHA / (2 * n), dof) * (hi - lo) / (2 * stats.t.ppf(0.5 + LEVEL / 2, dof))
    s_lo, s_hi = d - strict, d + strict
    different = [verdict_of(*bounds) == "different" for bounds in zip(s_lo, s_hi, margin)]
    equivalent = [verdict_of(*bounds) == "equivalent" for bounds in zip(lo, hi, margin)]
    with np.errstate(invalid="ignore", divide="ignore"):
        reach = np.maximum(np.abs(lo), np.abs(hi)) / margin         # how far each interval reaches, in margins
        clearance = np.where(d > 0, s_lo, -s_hi) / np.where(margin > 0, margin, 1.0)
    if any(different):
        k = int(np.argmax(np.where(different, clearance, -np.inf)))
        verdict = "different"
    else:
        k = int(np.nanargmax(reach))
        verdict = "equivalent" if all(equivalent) else "inconclusive"
    factor = 1.0 if verdict != "inconclusive" else max(
        more_data(d[i], lo[i], hi[i], margin[i]) for i in range(n) if not equivalent[i])
    return Judgement(quantity, float(d[k]), float(lo[k]), float(hi[k]), float(margin[k]), verdict, float(x[k]), n,
                     float(dof[k]), float(factor))
