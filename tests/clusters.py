"""Dense random clouds of beads for the solver's invariants (scene text), shared with the probes that run
in fresh processes."""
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
