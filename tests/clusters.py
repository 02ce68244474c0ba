"""Clouds and beds of beads as scene text, shared by several test files and the probes that run in fresh
processes: a dense random cloud for the solver's invariants, a bed falling onto a floor for the resumed runs."""
import math

import numpy as np

from scene_text import scene_toml

R = 0.0015


def cluster(variant, tangential, n=60, seed=3, box=None, spacing=2.6):
    """A dense random cloud of polydisperse beads with random velocities and spins, no gravity."""
    rng = np.random.default_rng(seed)
    per_side = int(math.ceil(n ** (1 / 3)))
    lattice = np.array([(a, b, c) for a in range(per_side) for b in range(per_side) for c in range(per_side)])[:n]
    pos = 0.0005 + (lattice + 0.5) * spacing * R + rng.uniform(-0.1, 0.1, (n, 3)) * R
    rad = rng.uniform(0.8, 1.2, n) * R
    particles = [dict(position=p, velocity=rng.normal(0, 0.3, 3), angular_velocity=rng.normal(0, 100, 3), radius=r)
                 for p, r in zip(pos, rad)]
    return scene_toml(particles=particles, variant=variant, tangential=tangential, restitution=0.9, friction=0.3,
                      box=box, duration=3e-3, output_interval=3e-4)


def bed(duration):
    """300 frictional beads (history springs) falling onto a floor in a box periodic in x and z: every part of
    the State is in use (particle and wall springs, image counts, neighbour rebuilds)."""
    rng = np.random.default_rng(1)
    side = 10
    length = side * 2.4 * R
    particles = []
    for k in range(300):
        a, b, c = k % side, (k // side) % side, k // (side * side)
        particles.append(dict(position=((a + 0.5) * 2.4 * R, 1.2 * R + c * 2.4 * R, (b + 0.5) * 2.4 * R),
                              velocity=rng.normal(0, 0.2, 3), radius=R * rng.uniform(0.85, 1.0)))
    return scene_toml(particles=particles, planes=[((0, 0, 0), (0, 1, 0))],
                      box=((0, 0, 0), (length, 1.0, length), (True, False, True)), gravity=(0, -9.81, 0),
                      restitution=0.7, friction=0.3, tangential="history", duration=duration, output_interval=1e-3)
