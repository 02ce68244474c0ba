"""Verdicts as equivalence tests (two one-sided tests, read as a confidence interval against a margin).

For two cases A and B and one quantity, the difference d = A - B has a confidence interval from the t-distribution
with the degrees of freedom actually available (Welch-Satterthwaite for the two sides). With a margin m fixed in
advance (comparison/margins.py: the effect of the inputs' measured uncertainty, ASME V&V 20), the deciding interval
gives the verdict:
  equivalent    it lies wholly inside [-m, +m]          (a 90 % interval: the TOST equivalence test at 5 %)
  different     it lies wholly beyond the margin        (above +m or below -m)
  inconclusive  it straddles a margin's edge: more replicas or flow time are needed (`more_data`: about how much)
Whether the interval excludes 0 is its own answer (`nonzero`): "a real but negligible difference" is `equivalent`
and nonzero. A margin known only to within its own error (`Margin.se`) counts at its low end for `equivalent` and
its high end for `different`, so neither verdict hangs on the margin's noise.

Profiles (one value per 1.5 D bin) are judged bin by bin: `equivalent` needs every bin's 90 % interval inside (an
intersection-union test: no multiplicity correction is needed), `different` needs one bin whose interval at the
Bonferroni level 1 - 0.10 / bins lies beyond the margin (so a profile of many bins is not more often falsely
`different` than a scalar). The row reported is the deciding bin, with the interval that decided and its level:
the family-level interval of the most different bin (different), of the bin that reaches furthest (inconclusive:
it straddles), or the 90 % interval of the bin that reaches furthest (equivalent).

Noise of one case (`pooled`): R independent replicas (beds settled from different sample seeds), each with its
Flyvbjerg-Petersen error. The variance of the replica mean is the within-run errors' (sum of se^2 / R^2,
Welch-Satterthwaite dof); where the replica means scatter more than those errors allow (one chi-square test over the
quantity's bins, (R - 1) x bins dof, at 10 %), it is scaled by the excess, chi2 / dof, so a bed-to-bed variation
that the within-run blocks cannot see widens the interval, with the dof the whole profile gives the excess. One
replica of such a case (`replica_estimate`, the replica pairs of the calibration) carries the same factor.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import stats

LEVEL = 0.90                 # two-sided confidence of the equivalence intervals (TOST at 5 %)
FAMILY_ALPHA = 0.10          # familywise error of a `different` call over a profile's bins
VERDICTS = ("equivalent", "different", "inconclusive")


@dataclass(frozen=True)
class Margin:
    """An equivalence margin: `fraction` of the reference's value in the same bin (scale "value"), or of the
    reference's plug speed (mean |<v>| over its bins, scale "plug_speed") for the mean velocities, whose own value
    may be near zero; `se` is the standard error of the fraction (a margin estimated from runs carries its own)."""
    fraction: float
    scale: str               # "value" (the quantity itself, per bin) or "plug_speed"
    source: str
    se: float = 0.0
    origin: str = "fallback"  # "sensitivity" (from the Fig. 12 sweeps) or "fallback" (no sweep among the runs)


# The fallback margins, used only where no sensitivity sweep is among the runs (comparison/margins.py says so in
# every row it judges): the paper's own accuracy standard for all relevant quantities.
MARGINS = {
    "mass_flow_rate": Margin(0.05, "value", "fallback, no sensitivity sweep: the paper's 5 % standard (N = 15 "
                             "because its error is 'less than 5 % for all relevant quantities', Section 4.2)"),
    "v_mean": Margin(0.05, "plug_speed", "fallback, no sensitivity sweep: the paper's 5 % standard, of the plug "
                     "speed (mean |<v>| across the window)"),
    "u_mean": Margin(0.05, "plug_speed", "fallback, no sensitivity sweep: 5 % of the plug speed, half the "
                     "0.1 |<v>| the plug-flow criterion allows for <u>"),
    "v_fluct": Margin(0.05, "value", "fallback, no sensitivity sweep: the paper's 5 % standard"),
    "u_fluct": Margin(0.05, "value", "fallback, no sensitivity sweep: the paper's 5 % standard"),
    "beta": Margin(0.05, "value", "fallback, no sensitivity sweep: the paper's 5 % standard"),
}


@dataclass(frozen=True)
class Estimate:
    """A case's value of one quantity (arrays over bins, or scalars) with its standard error and dof."""
    value: np.ndarray
    se: np.ndarray
    dof: np.ndarray
    replicas: int = 1
    source: str = "within"      # "within" (the blocks' errors) or "between" (scaled by the replicas' excess scatter)


def _replica_arrays(values, ses, dofs):
    return tuple(np.asarray(a, float).reshape((-1,) + np.shape(values)[1:]) for a in (values, ses, dofs))


def _bed_to_bed(values, ses):
    """The factor (>= 1, one per quantity) by which the replicas' scatter exceeds their own errors, and its dof.
    One chi-square test over all the bins of a profile, (R - 1) x bins dof, at 10 %: where the replica means scatter
    beyond their errors, every bin's within-run variance is scaled by chi2 / dof (a Birge ratio), so a bed-to-bed
    variation the blocks cannot see widens the interval with the dof the whole profile gives it, not the R - 1 of
    one bin (with few replicas, a per-bin test fires by chance in a tenth of the bins and leaves them 2 dof)."""
    r = len(values)
    if r < 2:
        return 1.0, np.inf
    mean = values.mean(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        terms = ((values - mean) / ses) ** 2
    ok = np.all(np.isfinite(terms), axis=0)
    dof = float((r - 1) * np.count_nonzero(ok))
    if dof == 0:
        return 1.0, np.inf
    chi2 = float(terms[:, ok].sum()) if np.ndim(ok) else float(terms.sum())
    if chi2 <= stats.chi2.ppf(0.90, dof):
        return 1.0, np.inf
    return chi2 / dof, dof


def _with_scatter(var, dof, factor, factor_dof):
    """The variance scaled by the bed-to-bed factor, and the dof of the product (1/dof adds)."""
    if factor == 1.0:
        return var, dof, "within"
    with np.errstate(invalid="ignore", divide="ignore"):
        return var * factor, 1.0 / (1.0 / dof + 1.0 / factor_dof), "between"


def pooled(values, ses, dofs) -> Estimate:
    """The mean of R independent replicas (along the first axis: one value, or one profile, per replica)."""
    values, ses, dofs = _replica_arrays(values, ses, dofs)
    r = len(values)
    mean = values.mean(axis=0)
    v_within = (ses ** 2).sum(axis=0) / r ** 2
    with np.errstate(invalid="ignore", divide="ignore"):
        dof_within = v_within ** 2 / ((ses ** 2 / r ** 2) ** 2 / dofs).sum(axis=0)
    var, dof, source = _with_scatter(v_within, dof_within, *_bed_to_bed(values, ses))
    return Estimate(mean, np.sqrt(var), dof, r, source)


def replica_estimate(values, ses, dofs, k: int) -> Estimate:
    """Replica k alone, with the noise the pooled estimator gives one replica: its within-run error, scaled where
    the case's replicas scatter beyond their errors by the same bed-to-bed factor."""
    values, ses, dofs = _replica_arrays(values, ses, dofs)
    var, dof, source = _with_scatter(ses[k] ** 2, dofs[k], *_bed_to_bed(values, ses))
    return Estimate(values[k], np.sqrt(var), dof, 1, source)


def difference(a: Estimate, b: Estimate, level: float = LEVEL):
    """d = a - b, its interval (lo, hi) at `level` and the Welch-Satterthwaite dof (arrays like the estimates)."""
    d = np.asarray(a.value, float) - np.asarray(b.value, float)
    va, vb = np.asarray(a.se, float) ** 2, np.asarray(b.se, float) ** 2
    with np.errstate(invalid="ignore", divide="ignore"):
        dof = (va + vb) ** 2 / (va ** 2 / a.dof + vb ** 2 / b.dof)
        dof = np.where((va + vb) == 0, np.inf, dof)
        half = stats.t.ppf(0.5 + level / 2, dof) * np.sqrt(va + vb)
    return d, d - half, d + half, dof


def verdict_of(lo: float, hi: float, margin: float, margin_high: float | None = None) -> str:
    """equivalent / different / inconclusive for one interval against +-margin (`margin_high`, the margin's upper
    end where it carries an error, for `different`; `margin` is then its lower end)."""
    high = margin if margin_high is None else margin_high
    if not (np.isfinite(lo) and np.isfinite(hi) and np.isfinite(margin) and np.isfinite(high)):
        return "inconclusive"
    if -margin <= lo and hi <= margin:
        return "equivalent"
    if lo > high or hi < -high:
        return "different"
    return "inconclusive"


def nonzero(lo: float, hi: float) -> bool:
    """The interval excludes 0: a difference is there, whatever its size against the margin."""
    return bool(lo > 0 or hi < 0)


def more_data(d: float, lo: float, hi: float, margin: float) -> float:
    """About how many times the replicas (or the flow time) must grow for an undecided interval to decide, the
    interval shrinking as 1/sqrt(data): to fit inside the margin where |d| < margin, to clear it where not."""
    if verdict_of(lo, hi, margin) != "inconclusive":
        return 1.0
    half = 0.5 * (hi - lo)
    room = abs(margin - abs(d))
    return float((half / room) ** 2) if room > 0 else float("inf")


def margin_of(quantity: str, reference: Estimate, v_mean: Estimate | None = None, margins=None) -> np.ndarray:
    """The margin (absolute, per bin) of `quantity` against the reference case: a fraction of its value per bin, or
    of its plug speed, mean |<v>| over the bins of `v_mean`, the reference's <v> (for `v_mean` itself, `reference`).
    <u> has no plug speed of its own (it is about zero in a plug), so its margin needs the reference's <v>.
    `margins` (quantity -> Margin) defaults to the fallback MARGINS."""
    return _scaled(quantity, reference, v_mean, margins)[0]


def _scaled(quantity, reference, v_mean, margins):
    """(margin, its standard error), absolute and per bin."""
    m = (margins or MARGINS)[quantity]
    value = np.abs(np.asarray(reference.value, float))
    if m.scale == "plug_speed":
        if v_mean is None and quantity != "v_mean":
            raise ValueError(f"the {quantity} margin is {m.fraction:g} of the reference's plug speed: pass its "
                             "v_mean estimate")
        speed = np.abs(np.asarray((reference if v_mean is None else v_mean).value, float))
        scale = np.full(value.shape, np.nanmean(speed))
    else:
        scale = value
    return m.fraction * scale, m.se * scale


@dataclass(frozen=True)
class Judgement:
    """One row of agreement.csv: the deciding bin's difference, the interval that decided, its level, the margin
    (and its ends where it carries an error), the verdict and whether the interval excludes 0."""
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
    nonzero: bool = False
    level: float = LEVEL
    margin_low: float = float("nan")
    margin_high: float = float("nan")
    zero_coverage: float = float("nan")   # share of the bins whose 90 % interval covers 0
    half_width: float = float("nan")      # the median over the bins of the 90 % interval's half-width


MARGIN_LEVEL = 0.90          # the margin's own interval (its low end for `equivalent`, its high end for `different`)


def judge(quantity: str, a: Estimate, b: Estimate, x_over_w=None, margin=None, v_mean: Estimate | None = None,
          margins=None, margin_se=None) -> Judgement:
    """The equivalence verdict of `quantity` between cases a and b (b the reference that scales the margin; its
    `v_mean` estimate gives the plug speed of the u_mean margin). `margins` (quantity -> Margin) or an absolute
    `margin` (with `margin_se`) override the fallback MARGINS."""
    if margin is None:
        margin, margin_se = _scaled(quantity, b, v_mean, margins)
    margin = np.atleast_1d(np.broadcast_to(np.asarray(margin, float), np.shape(b.value)))
    margin_se = np.atleast_1d(np.broadcast_to(np.asarray(0.0 if margin_se is None else margin_se, float),
                                              margin.shape))
    z = stats.norm.ppf(0.5 + MARGIN_LEVEL / 2)
    m_lo, m_hi = np.maximum(margin - z * margin_se, 0.0), margin + z * margin_se
    d, lo, hi, dof = (np.atleast_1d(x) for x in difference(a, b))
    x = np.atleast_1d(np.nan if x_over_w is None else np.asarray(x_over_w, float))
    x = np.broadcast_to(x, d.shape)
    ok = np.isfinite(d) & np.isfinite(lo) & np.isfinite(hi) & np.isfinite(margin) & np.isfinite(m_hi)
    if not ok.any():
        return Judgement(quantity, np.nan, np.nan, np.nan, float(np.nanmax(margin)) if margin.size else np.nan,
                         "inconclusive", np.nan, 0, np.nan, np.inf)
    d, lo, hi, dof, margin, m_lo, m_hi, x = (v[ok] for v in (d, lo, hi, dof, margin, m_lo, m_hi, x))
    n = len(d)
    family = 1 - FAMILY_ALPHA / n                     # the Bonferroni level of a `different` call (n = 1: LEVEL)
    with np.errstate(invalid="ignore", divide="ignore"):
        widen = np.where(hi > lo, stats.t.ppf(0.5 + family / 2, dof) / stats.t.ppf(0.5 + LEVEL / 2, dof), 1.0)
    f_lo, f_hi = d - widen * (d - lo), d + widen * (hi - d)
    different = np.array([verdict_of(*v) == "different" for v in zip(f_lo, f_hi, m_lo, m_hi)])
    equivalent = np.array([verdict_of(*v) == "equivalent" for v in zip(lo, hi, m_lo)])
    with np.errstate(invalid="ignore", divide="ignore"):
        scale = np.where(margin > 0, margin, 1.0)
        clearance = np.where(d > 0, f_lo, -f_hi) / scale                # how far beyond zero, in margins
        reach = np.maximum(np.abs(lo), np.abs(hi)) / scale              # how far each interval reaches
        f_reach = np.maximum(np.abs(f_lo), np.abs(f_hi)) / scale
    if different.any():
        k, verdict = int(np.argmax(np.where(different, clearance, -np.inf))), "different"
        lo_k, hi_k, level = f_lo[k], f_hi[k], family
    elif equivalent.all():
        k, verdict = int(np.nanargmax(reach)), "equivalent"
        lo_k, hi_k, level = lo[k], hi[k], LEVEL
    else:
        k, verdict = int(np.nanargmax(np.where(equivalent, -np.inf, f_reach))), "inconclusive"
        lo_k, hi_k, level = f_lo[k], f_hi[k], family
    factor = 1.0 if verdict != "inconclusive" else more_data(d[k], lo_k, hi_k, margin[k])
    return Judgement(quantity, float(d[k]), float(lo_k), float(hi_k), float(margin[k]), verdict, float(x[k]), n,
                     float(dof[k]), float(factor), nonzero(lo_k, hi_k), float(level), float(m_lo[k]),
                     float(m_hi[k]), float(np.mean((lo <= 0) & (hi >= 0))), float(np.median(0.5 * (hi - lo))))
