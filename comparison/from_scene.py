"""What a run's statistics take from the scene stored in it (Section 3.3): the channel between its side walls, the
depth between its glass walls, the [statistics] y window, slit plane and start time. Command-line options only
override these; a run without a scene (synthetic trajectories) falls back to its box.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from granval.scene import Scene
from granval.trajectory import Trajectory


@dataclass(frozen=True)
class Setting:
    """The statistics settings of one run, each with where it came from (for the command's report line)."""
    y_window: tuple[float, float] | None
    slit_y: float | None
    t_start: float
    depth: float | None
    x_range: tuple[float, float] | None
    sources: dict


def walls_span(scene: Scene, axis: int) -> tuple[float, float] | None:
    """The gap between the two plane walls facing each other along `axis` (normals +e and -e), if the scene has
    them: the channel's side walls (x) or its front and back glass (z)."""
    lo = [p.point[axis] for p in scene.planes if np.isclose(p.normal[axis], 1.0)]
    hi = [p.point[axis] for p in scene.planes if np.isclose(p.normal[axis], -1.0)]
    if not lo or not hi or max(lo) >= min(hi):
        return None
    return float(max(lo)), float(min(hi))


def settings_of(traj: Trajectory, scene: Scene | None, *, y_window=None, slit_y=None, t_start=None,
                depth=None) -> Setting:
    """The run's own settings, each replaced by the given value where one is given (not None)."""
    stats = scene.statistics if scene is not None else None
    sources = {}

    def pick(name, given, known, where):
        if given is not None:
            sources[name] = "option"
            return given
        if known is not None:
            sources[name] = where
        return known

    glass = walls_span(scene, 2) if scene is not None else None
    box_depth = float(traj.box_hi[2] - traj.box_lo[2])
    known_depth = (glass[1] - glass[0]) if glass else (box_depth if box_depth > 0 else None)
    # across x the box decides where there is one (channel_profile's default); else the side walls
    sides = walls_span(scene, 0) if scene is not None and not traj.box_hi[0] > traj.box_lo[0] else None
    if sides is not None:
        sources["x_range"] = "the side walls"
    return Setting(
        y_window=pick("y_window", tuple(y_window) if y_window is not None else None,
                      stats.y_window if stats else None, "[statistics] y_window"),
        slit_y=pick("slit_y", slit_y, stats.slit_y if stats else None, "[statistics] slit_y"),
        t_start=pick("t_start", t_start, stats.start if stats else None, "[statistics] start") or 0.0,
        depth=pick("depth", depth, known_depth, "the glass walls" if glass else "the box"),
        x_range=sides,
        sources=sources)
