"""A bead crossing the seam of a plate: LIGGGHTS tiles a plate into two triangles (liggghts_inputs/render.py), each
with its own contact history; the Numba plate is one parallelogram. Rolling down a 20 deg plate (a loaded sticking
spring) and sliding down it (the spring at the cap), the bead crosses the diagonal seam: the two engines stay
together to round-off (measured: docs/verification-benchmarks.md, section 3)."""
import math

import numpy as np
import pytest

from like_for_like import run_both
from scene_text import scene_toml

R, ALPHA, G, K_N = 0.0015, math.radians(20.0), 9.81, 1.0e4


@pytest.mark.parametrize("friction, z", [(0.5, 0.0), (0.05, 0.001)])  # rolls (tan a < 3.5 mu), slides
def test_bead_crossing_the_triangle_seam(liggghts, tmp_path, friction, z):
    mass = 2600.0 * 4.0 / 3.0 * math.pi * R ** 3
    rest = mass * G * math.cos(ALPHA) / K_N  # the resting overlap: no bounce at the start
    text = scene_toml(particles=[dict(position=(-0.006, R - rest, z), radius=R)],
                      segments=[((-0.01, 0.0, -0.01), (0.02, 0.0, 0.0), (0.0, 0.0, 0.02))],  # seam: x = z
                      friction=friction, restitution=0.5, normal_stiffness=K_N, variant="liggghts",
                      tangential="history", steps_per_collision=20,
                      gravity=(G * math.sin(ALPHA), -G * math.cos(ALPHA), 0.0), duration=0.1, output_interval=0.002)
    a, b = run_both("liggghts", text, tmp_path)
    side = a.position[:, 0, 0] - a.position[:, 0, 2]
    assert side[0] < -0.005 and side[-1] > 0.004  # it crossed the seam, well inside the plate
    slip = a.velocity[:, 0, 0] + R * a.angular_velocity[:, 0, 2]
    if friction > 0.1:
        assert np.abs(slip).max() < 1e-3 * np.abs(a.velocity[:, 0, 0]).max()  # rolled (spring loaded, sticking)
    else:
        assert slip[-1] > 0.5 * a.velocity[-1, 0, 0]  # slid
    assert np.abs(b.position - a.position).max() < 1e-12
    assert np.abs(b.velocity - a.velocity).max() < 1e-10
    assert np.abs(b.angular_velocity - a.angular_velocity).max() < 1e-7
