"""The N at which each friction model's own error falls below the Appendix A margins (the softening study).

`softening-errors.csv` (comparison/soft.py `softening_rows`) holds, per case, tag and quantity, the error of a
setting (k_n, N) against its friction model's resolved reference (k_n = 1e5 N/m, N = 50) with its 90 % interval.
`resolved_n` asks, per case, model (engine, friction model, integrator), quantity and k_n: which is the smallest N
tried from which on every interval lies wholly inside +-margin (the rule of an `equivalent` verdict,
comparison/equivalence.py); "not reached" where none does. A point inside below one outside does not count: the
answer holds for every larger N tried at that k_n.

The margins are Appendix A's (comparison/margins.py): agreement.csv's `margin_fraction` of each case and quantity
(the same fraction of the reference's value, or of its plug speed for <v> and <u>, in every row), in percent as the
errors are; without an agreement.csv the explicit fallback (equivalence.MARGINS), labelled so.
"""
from __future__ import annotations

import math

import numpy as np

from granval.comparison.equivalence import MARGINS

RESOLVED_COLUMNS = ("model", "quantity", "normal_stiffness", "steps_per_collision", "error", "margin", "within",
                    # after the fixed columns: where the row comes from
                    "case", "engine", "tangential", "integrator", "error_at", "ci_low", "ci_high", "tried",
                    "margin_origin")
NOT_REACHED = "not reached"


def margin_percents(agreement: list[dict] | None) -> dict[tuple[str, str], tuple[float, str]]:
    """(case, quantity) -> (margin in %, its origin) from agreement.csv's rows (the median `margin_fraction` over
    the case's rows of that quantity; replica pairs included: their margins are the same fractions); the fallback
    margins under the key ("", quantity) for every case without rows."""
    out = {("", q): (100.0 * m.fraction, "fallback (no agreement.csv margin)") for q, m in MARGINS.items()}
    groups: dict[tuple[str, str], list[dict]] = {}
    for r in agreement or []:
        groups.setdefault((str(r["case"]), str(r["quantity"])), []).append(r)
    for key, rows in groups.items():
        if "margin_fraction" not in rows[0]:
            raise ValueError("agreement.csv has no margin_fraction column (written before margins were recorded as "
                             "fractions): rebuild it with `granval agreement`")
        fractions = [f for f in (_number(r["margin_fraction"]) for r in rows) if math.isfinite(f)]
        if fractions:
            out[key] = (100.0 * float(np.median(fractions)), str(rows[0].get("margin_origin") or ""))
    return out


def _margin(margins: dict, case: str, quantity: str) -> tuple[float, str]:
    return margins.get((case, quantity)) or margins[("", quantity)]


def _number(value) -> float:
    """A CSV cell as a float: an empty one (pandas writes NaN so) is nan."""
    return math.nan if value in ("", None) else float(value)


def _inside(row: dict, margin: float) -> bool:
    lo, hi = _number(row["ci_low"]), _number(row["ci_high"])
    return math.isfinite(lo) and math.isfinite(hi) and -margin < lo and hi < margin


def _model_name(engine: str, tangential: str, integrator: str, law: str) -> str:
    """"static", "history rk2", "liggghts history", "history liggghts law": the paper's code and law unnamed."""
    return " ".join(word for word in (engine if engine != "numba" else "", tangential,
                                      integrator if integrator != "verlet" else "", law) if word)


def resolved_n(rows: list[dict], margins: dict[tuple[str, str], tuple[float, str]]) -> list[dict]:
    """One row per case, model, quantity and k_n of softening-errors.csv's `rows` (numbers as numbers; the
    references left out, they are what the others are judged against): the smallest N tried from which on every
    interval lies inside its margin (`margins` as `margin_percents` gives them), its error and that margin, within
    "yes"; else steps_per_collision "not reached", within "no", and the error at the largest N tried."""
    series: dict[tuple, list[dict]] = {}
    for r in rows:
        if r.get("role") == "reference":
            continue
        law = "liggghts law" if "liggghtslaw" in str(r.get("tag") or "") else ""
        key = (str(r["case"]), str(r.get("engine") or "numba"), str(r["tangential"]),
               str(r.get("integrator") or "verlet"), law, str(r["quantity"]), float(r["normal_stiffness"]))
        series.setdefault(key, []).append(r)
    out = []
    for (case, engine, tangential, integrator, law, quantity, k_n), group in series.items():
        group = sorted(group, key=lambda r: float(r["steps_per_collision"]))
        margin, origin = _margin(margins, case, quantity)
        inside = [_inside(r, margin) for r in group]
        first = next((i for i in range(len(group)) if all(inside[i:])), None)
        shown = group[first] if first is not None else group[-1]
        n = float(shown["steps_per_collision"])
        out.append(dict(model=_model_name(engine, tangential, integrator, law), quantity=quantity, normal_stiffness=k_n,
                        steps_per_collision=n if first is not None else NOT_REACHED,
                        error=_number(shown["error_percent"]), margin=margin,
                        within="yes" if first is not None else "no", case=case, engine=engine,
                        tangential=tangential, integrator=integrator, error_at=n, ci_low=_number(shown["ci_low"]),
                        ci_high=_number(shown["ci_high"]),
                        tried=" ".join(f"{float(r['steps_per_collision']):g}" for r in group), margin_origin=origin))
    return sorted(out, key=lambda r: (r["case"], r["model"], r["quantity"], -r["normal_stiffness"]))
