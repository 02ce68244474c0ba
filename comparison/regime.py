"""Is the measuring window channel flow? The criteria a window must meet before its statistics stand for the
paper's channel (Section 3.3, Figs. 3-4: a flat plug moving down between the walls, dense, above the hopper):

  plug       |<u>| < 0.1 |<v>| in every bin (the flow is vertical, not converging toward the slit)
  flat       <v> varies by at most 5 % of its mean over the core, |x/W| < 0.3
  dense      beta > 0.55 in the core (a packed flow, not a falling cloud)
  above      the window starts above the top of the hopper plates (outside the converging section)
"""
from __future__ import annotations

import math

import numpy as np
import pandas as pd

CORE = 0.3
PLUG_RATIO = 0.1
FLATNESS = 0.05
DENSE_BETA = 0.55


def hopper_top(y: float, half_width: float, slit: float, angle_deg: float) -> float:
    """Height of the plates' upper edge: they rise from the slit edge to the wall at alpha from the horizontal."""
    return y + (half_width - 0.5 * slit) * math.tan(math.radians(angle_deg))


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
    return all(met for _, _, met in regime.values())
