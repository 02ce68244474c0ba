"""A run's statistics carry its bed top (comparison/runstats.bed_top): the surface above the slit and the arrival
speed of the beads landing on it, the drag zone's terminal velocity and bottom, and a Numba run's memory per particle
(granval/limits.py's estimate for its model), on a made-up trajectory of the ci channel's scene."""
import math
from pathlib import Path

import numpy as np
import pytest

from granval.comparison.runstats import run_statistics
from granval.limits import bytes_per_particle
from granval.scene import parse_scene
from granval.trajectory import TrajectoryWriter

SCENE = Path(__file__).parents[2] / "scenes" / "channel_smooth.toml"
D = 0.003


def test_the_statistics_hold_the_surface_the_arrival_speed_and_the_memory(tmp_path):
    text = SCENE.read_text()
    scene = parse_scene(text, str(SCENE), "ci")
    lo, hi = scene.box.lo, scene.box.hi
    assert scene.drag is not None and scene.statistics.y_window == (0.025, 0.045)
    rng = np.random.default_rng(5)
    section = (hi[0] - lo[0]) * (hi[2] - lo[2])
    surface, top = 0.06, float(hi[1])
    n_bed = int(0.55 * section * (surface - lo[1]) / (math.pi / 6 * D ** 3))
    n_rain = int(0.03 * section * (top - surface) / (math.pi / 6 * D ** 3))
    n = n_bed + n_rain
    out = tmp_path / "channel_smooth.r1.numba-static.h5"
    writer = TrajectoryWriter(out, radius=np.full(n, D / 2), mass=np.full(n, 3.7e-5), fixed=np.zeros(n, bool),
                              box_lo=lo, box_hi=hi, periodic=scene.box.periodic,
                              attrs=dict(engine="numba", tangential="static", integrator="verlet", scene=text,
                                         scene_path=str(SCENE), preset="ci"))
    interval = scene.time.output_interval
    for k in range(int(round(scene.time.duration / interval)) + 1):
        y = np.concatenate([rng.uniform(lo[1], surface, n_bed), rng.uniform(surface, top, n_rain)])
        position = np.column_stack([rng.uniform(lo[0], hi[0], n), y, rng.uniform(lo[2], hi[2], n)])
        velocity = np.zeros((n, 3))
        velocity[:, 1] = np.where(np.arange(n) < n_bed, -0.05, -0.8)
        writer.append(k, k * interval, position=position, image=np.zeros((n, 3), np.int32), velocity=velocity,
                      angular_velocity=np.zeros((n, 3)), kinetic_energy=0.0)
    writer.close()

    info = run_statistics(out, "ci")["info"]
    slit = scene.statistics.slit_y
    assert info["bed_height"] == pytest.approx(surface - slit, abs=D)
    assert info["surface_low"] <= info["bed_height"] <= info["surface_high"]
    assert info["surface_frames"] > 10
    assert info["arrival_speed"] == pytest.approx(0.8) and info["arrival_samples"] > 50
    assert info["terminal_velocity"] == scene.drag.terminal_velocity
    assert info["drag_bottom"] == pytest.approx(scene.drag.lo[1] - slit)
    assert info["numba_bytes_per_particle"] == pytest.approx(bytes_per_particle(
        rotation=True, history=False, walls=len(scene.planes) + len(scene.segments), skin=scene.skin))
