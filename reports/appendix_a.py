"""Appendix A of Goetsch & Regele (2015): what is compared with what, and what kind of question each pair asks.

Runs are files `<case>.r<K>.<tag>.h5` under runs/<preset>/: the case is a scene, with `-a<alpha>` where the hopper
angle was changed; K numbers the independent replica (its own bed, settled from another sample seed); the tag is
`<engine>-<tangential>[-liggghtslaw|-lammpslaw][-mu<MU>|-e<E>]`. The run matrix (granval/matrix.toml, expanded by
granval/matrix.py) lists the runs, the tags' labels, the cases and the pairs; this module reads them from it for the
report and the pipeline's steps. Every pair is judged by the same margins (comparison/margins.py), fixed
by a rule written before the runs; what differs between pairs is only the kind of question:
  same-law  one contact law in two codes (Numba with LIGGGHTS' or LAMMPS' laws against that code): no real
            difference (`different` only as a false alarm)
  model     static (Eq. 16) against history (Eqs. 12-15): within one code, the paper's own pair (Numba static
            against LIGGGHTS history, `PAPER_PAIR`), and Numba static against LAMMPS history
  reference two codes that claim the same model but implement it differently (LIGGGHTS history against LAMMPS
            gran/hooke/history): `different` says the references' documented differences matter here
  variant   the paper's laws against LIGGGHTS' laws in one code (Numba): what the documented law differences do
  replica   one case, two independent replicas: must not be different (beyond the false-alarm rate)
  sweep     Fig. 12: a friction or restitution value against the base case
"""
from __future__ import annotations

from granval.matrix import KINDS, Pair, load, parse_name, replica_pairs

__all__ = ["CASES", "KINDS", "LABELS", "PAIRS", "SWEEP_BASE", "Pair", "pair_name", "parse_name", "replica_pairs",
           "sweep_label", "sweep_pairs"]

MATRIX = load()
LABELS = MATRIX.labels              # tag -> what the report calls it
CASES = MATRIX.case_labels()        # case -> what the report calls it
PAIRS = MATRIX.pairs                # the pairs each case compares where it has both runs
MODEL_CASES = tuple(c.case.name for c in MATRIX.cases if not c.sweeps)   # the cases of the model table
SWEEP_BASE = next((c.tags[0] for c in MATRIX.cases if c.sweeps), None)   # Fig. 12's base run

PAPER_PAIR = "numba-static vs liggghts-history"
WITHIN_ENGINE = ("numba-static vs numba-history", "liggghts-static vs liggghts-history")

# What the paper reports (Section 3.3 and Appendix A), quoted where the report compares.
PAPER_FINDINGS = (
    "Mean velocity profiles are roughly equivalent with the simplified (Eq. 16) and the full linear (Eq. 12) "
    "friction models; the full model costs additional computation and memory.",
    "Smooth-walled channel (Fig. 13): v' is closer to the experiment with the full linear model, though "
    "under-predicted by both.",
    "Rough-walled channel (Fig. 14): <v> at the wall agrees slightly better with the full linear model.",
    "Friction sweep (Fig. 12, mu 0-0.15, rough channel at alpha = 49.4 deg): decreasing mu increases <v> and u' at "
    "the walls; no mu gives better overall agreement with the experiment.",
    "Restitution sweep (e 0.9-1.0): a negligible effect on the velocity profiles.",
)


def sweep_pairs(tags) -> list[Pair]:
    """Fig. 12's pairs among `tags`: each swept run of the matrix against its base, named `mu<MU> vs base`."""
    return MATRIX.sweep_pairs(tags)


def pair_name(pair: Pair) -> str:
    """The `pair` column of agreement.csv: sweeps as `mu<MU> vs base` / `e<E> vs base`, others `a vs b`."""
    return f"{pair.a.split('-')[-1]} vs base" if pair.kind == "sweep" else pair.name


def sweep_label(tag: str, info: dict) -> str:
    """Legend label of a sweep run: the parameter it varies, with the base run's value where it varies none."""
    return MATRIX.sweep_label(tag, info)


# --- the bed's top (the regime check's landing and critical-height criteria) --------------------------------------

DRAIN_RUN = "hopper_drain.numba"   # `make hopper-drain PRESET=<preset>`: granval drain's RUN.drain.json / .csv
ROUGH_DRAIN_RUN = "hopper_drain-rough.numba"   # `make hopper-drain-rough`: the rough channel's hopper (angle, walls)


def drain_runs(case: str) -> tuple[str, ...]:
    """The drains whose H_c a case's bed is set beside, its own hopper's first: a rough-walled case's is the rough
    hopper's drain, then (where none ran) the smooth one's, named as such."""
    return (ROUGH_DRAIN_RUN, DRAIN_RUN) if case.startswith("channel_rough") else (DRAIN_RUN,)

# the one bed height the regime check sets beside H_c, stated once in the report
BED_HEIGHT_DEFINITION = ("Bed height, for the runs and for granval drain's H<sub>c</sub> alike: the bed's surface, "
                         "where the volume fraction of 1 D layers across the channel, going up from above the "
                         "hopper plates, first falls below half its bulk value (comparison/surface.py); the bead "
                         "tops stand a few D higher.")


def critical_height(stats, case: str = "channel_smooth") -> tuple[float | None, str]:
    """(H_c in m or None, where from): the critical height `granval drain` measured for the case's hopper
    (`drain_runs`), beside the runs, on the bed's surface: its RUN.drain.json's `critical_height`
    (`height_measure` "surface"), else comparison/drain.py's analysis of the windows in its RUN.drain.csv (one with
    a `bed_top` column: its `bed_height` is the surface). None where no drain ran for the preset, or an older
    drain measured the bead tops (not the height the runs' surface is: it would set two different heights side by
    side). A rough case read beside the smooth hopper's drain says so."""
    import json
    from pathlib import Path

    import pandas as pd

    from granval.comparison.drain import drain_of_history, on_surface
    folders = sorted({Path(s["run"]).parent for _, s in stats if s.get("run")})
    older = (" was measured on the bead tops by an older granval drain, not on the bed's surface: granval drain "
             "RUN measures it again")
    own = drain_runs(case)[0]
    for run in drain_runs(case):
        other = "" if run == own else f" (the smooth hopper's: no {own}.drain.json, make hopper-drain-rough)"
        for folder in folders:
            summary, windows = folder / f"{run}.drain.json", folder / f"{run}.drain.csv"
            if summary.exists():
                found = json.loads(summary.read_text())
                if not on_surface(found):
                    return None, f"not measured on the surface ({summary.name}{older})"
                angle = f", alpha = {found['angle']:g} deg" if found.get("angle") is not None else ""
                return float(found["critical_height"]), summary.name + angle + other
            if windows.exists():
                history = pd.read_csv(windows)
                if "bed_top" not in history:
                    return None, f"not measured on the surface ({windows.name}{older})"
                return drain_of_history(history).critical_height, windows.name + other
    return None, f"not measured (no {own}.drain.csv beside the runs: make hopper-drain PRESET=<preset>)"


def bed_top(runs: list[dict], critical: float | None) -> dict:
    """One case's bed top over its replicas (each run's statistics `info`, comparison/runstats.bed_top): the mean
    arrival speed and its error, the terminal velocity and the drag zone's bottom, the surface's mean and its lowest
    frame over all replicas, and the regime's two criteria on them (comparison/regime.bed_regime)."""
    import math

    import numpy as np

    from granval.comparison.regime import bed_regime

    def values(key):
        return [float(r["info"][key]) for r in runs if r["info"].get(key) is not None
                and math.isfinite(float(r["info"][key]))]
    arrival, err, low, mean = values("arrival_speed"), values("arrival_err"), values("surface_low"), \
        values("bed_height")
    terminal, bottom = values("terminal_velocity"), values("drag_bottom")
    top = dict(arrival=float(np.mean(arrival)) if arrival else None,
               arrival_err=float(np.sqrt(np.sum(np.square(err)))) / len(err) if err else None,
               terminal=terminal[0] if terminal else None, drag_bottom=bottom[0] if bottom else None,
               surface=float(np.mean(mean)) if mean else None, surface_low=min(low) if low else None,
               critical=critical)
    top["regime"] = bed_regime(top["arrival"], top["terminal"], top["surface_low"], critical)
    return top


def bed_line(case: str, top: dict, critical_source: str) -> str:
    """One sentence per case: where the beads land, how fast against v_t, and the surface against H_c."""
    def mm(v):
        return f"{1e3 * v:.0f}" if v is not None else "?"
    if top["arrival"] is None:
        return f"{case}: no bed surface measured in these statistics (statistics made before the surface was)."
    landing, above = top["regime"]["landing"], top["regime"]["above H_c"]
    speed = (f"beads land at {mm(top['arrival'])} +- {mm(top['arrival_err'])} mm/s"
             + (f", {landing[0]:.2g} x the drag zone's terminal velocity {mm(top['terminal'])} mm/s "
                f"({'within' if landing[2] else 'beyond'} the {landing[1]:g} x allowed)" if landing[0] is not None
                else " (no drag zone)"))
    where = (f"; the zone's bottom is {100 * (top['drag_bottom'] - top['surface']):.1f} cm above the mean surface"
             if top["drag_bottom"] is not None and top["surface"] is not None else "")
    if top["critical"] is None:
        hc = f"H_c {critical_source}"
    else:
        hc = (f"{'above' if above[2] else 'NOT above'} H_c = {100 * top['critical']:.1f} cm (granval drain, "
              f"{critical_source})")
    return (f"{case}: {speed}{where}. The bed surface is {100 * top['surface']:.1f} "
            f"cm above the slit on average, {100 * top['surface_low']:.1f} cm at its lowest frame: {hc}.")
