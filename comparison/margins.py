"""Margins with a physical meaning (ASME V&V 20): a model-form difference is negligible when it is smaller than the
change that the measured uncertainty of the inputs makes in the same quantity.

The inputs are the friction and restitution coefficients, mu = 0.092 +- 0.006 and e = 0.97 +- 0.01 for small glass
spheres (Foerster et al. 1994, whom the paper follows; `INPUT_UNCERTAINTY`). The sensitivities come from Fig. 12's
sweeps (mu = 0.05, base, 0.15 and e = 0.9, 0.95, base, 1 on the rough channel at alpha = 49.4 deg): per bin a
weighted least-squares slope of the replica-pooled value against the coefficient, its error widened by the scatter
about the line where that exceeds the errors (Birge ratio). mu = 0 is left out of the slope: it switches the
tangential model off, a different model rather than a neighbour of the base. The effect per bin is
sqrt((slope_mu u_mu)^2 + (slope_e u_e)^2); the margin is its root mean square over the bins, as a fraction of the
base case's scale (plug speed for <v> and <u>, the value per bin otherwise), with the slopes' noise taken out of the
mean square and its remaining error carried as `Margin.se`. The fraction applies to every case's own reference.

Without the sweep among the runs, `sensitivity_margins` returns the explicit fallback (equivalence.MARGINS, every
source saying "fallback"). `resolution` names the quantities whose margin the budget cannot resolve (the typical
interval half-width is not below it) or that no plausible difference can exceed (the whole sweep stays inside it).
"""
from __future__ import annotations

import numpy as np
import pandas as pd

from granval.comparison.equivalence import MARGINS, Margin, pooled
from granval.comparison.noise import QUANTITIES

# (standard uncertainty, source) of each input coefficient
INPUT_UNCERTAINTY = {
    "friction": (0.006, "mu = 0.092 +- 0.006, Foerster et al. (1994), glass spheres"),
    "restitution": (0.01, "e = 0.97 +- 0.01, Foerster et al. (1994), glass spheres"),
}
SCALES = {"mass_flow_rate": "value", "v_mean": "plug_speed", "u_mean": "plug_speed", "v_fluct": "value",
          "u_fluct": "value", "beta": "value"}


def _pooled(runs: list[dict], quantity: str):
    found = [r["estimates"][quantity] for r in runs if quantity in r.get("estimates", {})]
    if not found:
        return None
    return pooled(*([np.asarray(f[k], float) for f in found] for k in ("value", "se", "dof")))


def slope(x, values, ses):
    """Weighted least-squares slope of values (points along the first axis, bins after) against x, and its
    standard error, widened by the Birge ratio sqrt(chi2 / (n - 2)) where the points scatter beyond their errors."""
    x = np.asarray(x, float).reshape((-1,) + (1,) * (np.ndim(values) - 1))
    y, s = np.asarray(values, float), np.asarray(ses, float)
    with np.errstate(invalid="ignore", divide="ignore"):
        w = 1.0 / s ** 2
        xm, ym = (w * x).sum(0) / w.sum(0), (w * y).sum(0) / w.sum(0)
        sxx = (w * (x - xm) ** 2).sum(0)
        b = (w * (x - xm) * (y - ym)).sum(0) / sxx
        se = 1.0 / np.sqrt(sxx)
        n = len(y)
        if n > 2:
            chi2 = (w * (y - ym - b * (x - xm)) ** 2).sum(0)
            se = se * np.sqrt(np.maximum(chi2 / (n - 2), 1.0))
    return b, se


def _points(sweep: dict[str, list[dict]], coefficient: str, base_tag: str):
    """(coefficient values, tags) of the sweep runs that vary `coefficient` alone from the base (mu = 0 left out)."""
    base = sweep[base_tag][0]["info"]
    other = "restitution" if coefficient == "friction" else "friction"
    out = []
    for tag, runs in sweep.items():
        info = runs[0]["info"]
        if info.get(other) is None or abs(float(info[other]) - float(base[other])) > 1e-9:
            continue
        if coefficient == "friction" and float(info["friction"]) == 0.0:
            continue
        out.append((float(info[coefficient]), tag))
    return sorted(out)


def sensitivity_margins(sweep: dict[str, list[dict]] | None, base_tag: str = "numba-static", case: str = "sweep",
                        uncertainty=INPUT_UNCERTAINTY) -> dict[str, Margin]:
    """quantity -> Margin from the sweep's runs (tag -> its replicas' statistics), or the fallback MARGINS where the
    sweep is absent or too thin (fewer than two points of either coefficient) for a quantity."""
    if not sweep or base_tag not in sweep:
        return dict(MARGINS)
    out = {}
    for quantity in QUANTITIES:
        base = _pooled(sweep[base_tag], quantity)
        if base is None:
            out[quantity] = MARGINS[quantity]
            continue
        if SCALES[quantity] == "plug_speed":
            v = _pooled(sweep[base_tag], "v_mean")
            scale = np.full(np.shape(base.value), np.nanmean(np.abs(np.asarray(v.value, float))))
        else:
            scale = np.abs(np.asarray(base.value, float))
        effect2, noise2, var = 0.0, 0.0, 0.0
        used = []
        for coefficient, (u, _) in uncertainty.items():
            points = [(x, _pooled(sweep[tag], quantity)) for x, tag in _points(sweep, coefficient, base_tag)]
            points = [(x, e) for x, e in points if e is not None]
            if len(points) < 2:
                continue
            b, se = slope([x for x, _ in points], [np.asarray(e.value, float) for _, e in points],
                          [np.asarray(e.se, float) for _, e in points])
            with np.errstate(invalid="ignore", divide="ignore"):
                mu, sigma = np.atleast_1d(b * u / scale), np.atleast_1d(se * u / scale)
            keep = np.isfinite(mu) & np.isfinite(sigma)
            mu, sigma = mu[keep], sigma[keep]
            if not mu.size:
                continue
            used.append(f"{coefficient} ({len(points)} points)")
            effect2 = effect2 + np.mean(mu ** 2)
            noise2 = noise2 + np.mean(sigma ** 2)
            true2 = np.maximum(mu ** 2 - sigma ** 2, 0.0)
            var = var + np.sum(4 * true2 * sigma ** 2 + 2 * sigma ** 4) / mu.size ** 2
        if not used:
            out[quantity] = MARGINS[quantity]
            continue
        fraction = float(np.sqrt(max(effect2 - noise2, 0.0)))
        se = float(np.sqrt(var) / (2 * fraction)) if fraction > 0 else float(var ** 0.25)
        what = "plug speed" if SCALES[quantity] == "plug_speed" else "value (per bin)"
        out[quantity] = Margin(fraction, SCALES[quantity],
                               f"ASME V&V 20: the change the inputs' measured uncertainty ("
                               f"{'; '.join(s for _, s in uncertainty.values())}) makes, from the Fig. 12 sweep of "
                               f"{case} ({', '.join(used)}): {fraction:.3g} +- {se:.2g} of the reference's {what}",
                               se, "sensitivity")
    return out


def resolution(table: pd.DataFrame) -> pd.DataFrame:
    """Per case and quantity of agreement.csv: the median margin, the typical half-width of a 90 % interval (the
    median over the non-replica pairs of each row's median over its bins), the largest sweep difference in margins
    (the most any plausible input change moves the quantity), and `resolvable`: the half-width below the margin and
    the sweep reaching beyond it."""
    rows = []
    sweep = table[table["kind"] == "sweep"]
    with np.errstate(invalid="ignore", divide="ignore"):
        reach = (sweep["difference"].abs() / sweep["margin"]).groupby(sweep["quantity"]).max()
    for (case, quantity), group in table[table["kind"] != "replica"].groupby(["case", "quantity"], sort=False):
        half = float(np.nanmedian(group["half_width"] if "half_width" in group
                                  else 0.5 * (group["ci_high"] - group["ci_low"])))
        margin = float(np.nanmedian(group["margin"]))
        plausible = float(reach.get(quantity, np.nan))
        budget_ok = half < margin
        can_fail = not (np.isfinite(plausible) and plausible < 1.0)
        why = ("" if budget_ok and can_fail else
               "the budget cannot resolve the margin" if not budget_ok else
               "no plausible difference exceeds the margin (the whole sweep stays inside it)")
        rows.append(dict(case=case, quantity=quantity, margin=margin, half_width=half, sweep_reach=plausible,
                         resolvable=bool(budget_ok and can_fail), why=why))
    return pd.DataFrame(rows, columns=["case", "quantity", "margin", "half_width", "sweep_reach", "resolvable", "why"])
