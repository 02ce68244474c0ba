"""One run's statistics as the paper takes them, in one small JSON file (the pipeline's per-run statistic target).

The channel profile (Section 3.3, bins 1.5 D wide in the scene's [statistics] y window, from its start time on), the
mass flow rate through the slit plane, the six compared quantities with their Flyvbjerg-Petersen errors (noise.py), and
what the report says about the run: engine, version, tangential model, mu, e, alpha, steps, particles; the warm run
time (`run_seconds`) and the JIT compile and set-up before it (`compile_seconds`), apart; the settled bed's fastest
speed when the slit opened, whether it was at rest (and if not, that --allow-moving-bed let it run) against the
scene's [settle] rest_speed and cap; the bed's top (its surface and the beads' arrival speed on it, surface.py) and,
for a Numba run, the engine's memory per particle for its model (granval/limits.py's estimate). Where the [statistics] come from: the scene text stored in the run itself
(attrs['scene'], with the preset) and the overrides it ran with (attrs['overrides'], `overrides.overrides_of`), so a
statistic depends on the run and on comparison/*.py only.
"""
from __future__ import annotations

import json
from pathlib import Path

import pandas as pd

from granval.comparison.blocks import blocks_for
from granval.comparison.flow import mass_flow_rate
from granval.comparison.noise import channel_estimates, to_json
from granval.comparison.profiles import channel_profile
from granval.comparison.surface import trajectory_surface
from granval.generators import hopper_top
from granval.integrity import written_whole
from granval.limits import bytes_per_particle
from granval.overrides import overrides_of
from granval.scene import parse_scene
from granval.trajectory import read_trajectory

RUN_KEYS = ("engine", "engine_version", "tangential", "liggghts_tangential", "variant", "integrator", "dt",
            "steps", "run_seconds", "compile_seconds", "wall_s", "particle_steps_per_s", "ranks", "model_differences",
            "settled_time", "settled_max_speed", "settled_at_rest", "allow_moving_bed", "code_commit")


def run_statistics(run: str | Path, preset: str | None = None, *, n_blocks: int | None = None) -> dict:
    """Profile, flow rate and run facts of one trajectory, as a JSON-ready dict."""
    traj = read_trajectory(run)
    text = traj.attrs["scene"]
    scene = parse_scene(text, traj.attrs.get("scene_path") or "<run>", preset or None)
    stats = scene.statistics
    if stats is None:
        raise ValueError(f"{run}: the scene has no [statistics] section (y window, slit, start time)")
    blocks = n_blocks or blocks_for(int(round((traj.time[-1] - stats.start) * 30.0)))
    profile = channel_profile(traj, y_window=stats.y_window, t_start=stats.start, n_blocks=blocks)
    flow = mass_flow_rate(traj, stats.slit_y, t_start=stats.start, n_blocks=blocks) if stats.slit_y is not None \
        else None
    estimates, x_over_w = channel_estimates(traj, y_window=stats.y_window, t_start=stats.start, slit_y=stats.slit_y)
    attrs = traj.attrs
    free = int((~traj.fixed).sum())
    info = {key: _plain(attrs[key]) for key in RUN_KEYS if key in attrs}
    info.update(particles=int(len(traj.radius)), free_particles=free, frames=int(len(traj.time)),
                friction=scene.material.friction, restitution=scene.material.restitution,
                normal_stiffness=scene.contact.normal_stiffness, duration=scene.time.duration,
                angle=scene.hopper.angle if scene.hopper else None, preset=preset or "",
                hopper_top=hopper_top(scene.hopper.y, scene.hopper.half_width, scene.hopper.slit,
                                      float(overrides_of(attrs).get("angle", scene.hopper.angle)))
                if scene.hopper else None,
                scene_path=str(attrs.get("scene_path", "")), overrides=overrides_of(attrs),
                settle_rest_speed=scene.settle.rest_speed if scene.settle else None,
                settle_cap=scene.settle.duration if scene.settle else None)
    overrides = info["overrides"]
    # the run's scene text holds the file as written; the overrides say what the engine really ran with
    if "friction" in overrides:
        info["friction"] = float(overrides["friction"])
    if "restitution" in overrides:
        info["restitution"] = float(overrides["restitution"])
    if "angle" in overrides:
        info["angle"] = float(overrides["angle"])
    if "stiffness" in overrides:
        info["normal_stiffness"] = float(overrides["stiffness"])
    info["steps_per_collision"] = float(overrides.get("steps_per_collision", scene.time.steps_per_collision))
    info.update(bed_top(traj, scene, stats))
    if info.get("engine") == "numba":
        info["numba_bytes_per_particle"] = bytes_per_particle(
            rotation=info["friction"] > 0, history=info.get("tangential") == "history",
            walls=len(scene.planes) + len(scene.segments), skin=scene.skin, rk2=info.get("integrator") == "rk2")
    return dict(run=str(run), info=info, statistics=dict(y_window=list(stats.y_window or ()), slit_y=stats.slit_y,
                                                         start=stats.start, n_blocks=blocks),
                profile=profile.to_dict(orient="list"), profile_attrs={k: _plain(v) for k, v in profile.attrs.items()},
                flow=None if flow is None else dict(rate=flow.rate, err=flow.err, mass=flow.mass,
                                                    duration=flow.duration, crossings=flow.crossings),
                estimates=to_json(estimates, x_over_w))


def bed_top(traj, scene, stats) -> dict:
    """The bed's top while the window is averaged (comparison/surface.py), heights above the slit (m): the
    surface's mean, lowest and highest frame (`bed_height` is the mean), the arrival speed of the beads landing on
    it (m/s, with its block error and samples), the drag zone's terminal velocity and lower edge above the slit."""
    base = stats.slit_y if stats.slit_y is not None else (scene.hopper.y if scene.hopper else 0.0)
    if not stats.y_window:
        return {}
    drag = scene.drag
    s = trajectory_surface(traj, y_window=stats.y_window, t_start=stats.start, base=base,
                           zone_bottom=float(drag.lo[1]) if drag is not None else None)
    return dict(bed_height=s.mean, surface_low=s.low, surface_high=s.high, surface_frames=s.frames,
                arrival_speed=s.arrival_speed, arrival_err=s.arrival_err, arrival_samples=s.arrival_samples,
                terminal_velocity=drag.terminal_velocity if drag is not None else None,
                drag_bottom=float(drag.lo[1]) - base if drag is not None else None)


def write_statistics(stats: dict, out: str | Path) -> Path:
    """JSON, written to a temporary name and renamed: a make target is complete or absent."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    with written_whole(out) as partial:
        partial.write_text(json.dumps(stats, indent=1, allow_nan=True))
    return out


def read_statistics(path: str | Path) -> dict:
    try:
        return json.loads(Path(path).read_text())
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise ValueError(f"{path}: not a statistics JSON file ({err})") from None


def profile_of(stats: dict) -> pd.DataFrame:
    table = pd.DataFrame(stats["profile"])
    table.attrs.update(stats.get("profile_attrs", {}))
    return table


def _plain(value):
    """numpy scalars and bytes as JSON-ready Python values."""
    if isinstance(value, bytes):
        return value.decode()
    return value.item() if hasattr(value, "item") else value
