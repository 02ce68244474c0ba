"""Is the measuring window channel flow? The criteria a window must meet before its statistics stand for the
paper's channel (Section 3.3, Figs. 3-4: a flat plug moving down between the walls, dense, above the hopper):

  plug       |<u>| < 0.1 |<v>| in every bin (the flow is vertical, not converging toward the slit)
  flat       <v> varies by at most 5 % of its mean over the core, |x/W| < 0.3
  dense      beta > 0.55 in the core (a packed flow, not a falling cloud)
  above      the window starts above the top of the hopper plates (outside the converging section)
  landing    beads land on the bed at about the drag zone's terminal velocity v_t (Section 2.5: the zone slows
             them "before impacting the top of the bed"): arrival speed (comparison/surface.py) at most 1.5 v_t,
             2.25 times the kinetic energy of a bead at v_t, a free fall of 0.6 v_t^2 / g below the zone
  above H_c  the bed's surface stays above the critical height that `granval drain` measures for the preset
             (Section 3.2: m-dot is independent of the bed height only above it): its lowest frame above H_c,
             both the same height, the surface where the volume fraction of 1 D layers falls below half its bulk
             (comparison/surface.py: `bed_surface` for the flowing bed, `draining_surface` for the drain's)
"""
from __future__ import annotations

import math

import numpy as np
import pandas as pd

CORE = 0.3
PLUG_RATIO = 0.1
FLATNESS = 0.05
DENSE_BETA = 0.55
LANDING_RATIO = 1.5


def channel_regime(profile: pd.DataFrame, y_window, top: float | None) -> dict:
    """{criterion: (measured, limit, met)} for one case's (pooled) profile; see the module docstring."""
    p = profile[np.isfinite(profile["v_mean"])]
    core = p[np.abs(p["x_over_W"]) < CORE]
    plug_speed = float(np.abs(p["v_mean"]).mean()) if len(p) else np.nan
    ratio = float(np.abs(p["u_mean"]).max() / plug_speed) if len(p) else np.nan
    spread = float((core["v_mean"].max() - core["v_mean"].min()) / abs(core["v_mean"].mean())) if len(core) else np.nan
    beta = float(profile.loc[np.abs(profile["x_over_W"]) < CORE, "beta"].mean())
    out = {"plug": (ratio, PLUG_RATIO, bool(ratio < PLUG_RATIO)),
           "flat": (spread, FLATNESS, bool(spread <= FLATNESS)),
           "dense": (beta, DENSE_BETA, bool(beta > DENSE_BETA))}
    if top is not None and y_window:
        out["above"] = (float(y_window[0]), float(top), bool(y_window[0] > top))
    return out


def is_channel_flow(regime: dict) -> bool:
    """Every criterion met; one not measured (met None) is not met."""
    return all(met is True for _, _, met in regime.values())


def bed_regime(arrival_speed: float | None, terminal_velocity: float | None, surface_low: float | None,
               critical_height: float | None) -> dict:
    """{criterion: (measured, limit, met)} of the bed's top: `landing` (arrival speed / v_t against LANDING_RATIO)
    and `above H_c` (the surface's lowest height against the drain's H_c on the same surface measure, both above
    the slit, m); met is None where an input is not measured (no drag zone, no drain on the surface for the
    preset)."""
    def judged(value, limit, test):
        known = value is not None and limit is not None and math.isfinite(value) and math.isfinite(limit)
        return (value, limit, bool(test(value, limit)) if known else None)
    ratio = (arrival_speed / terminal_velocity if arrival_speed is not None and terminal_velocity
             else None)
    return {"landing": judged(ratio, LANDING_RATIO, lambda r, lim: r <= lim),
            "above H_c": judged(surface_low, critical_height, lambda h, hc: h > hc)}
