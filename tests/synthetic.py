"""Write prescribed particle motions as H5MD trajectories (through TrajectoryWriter), for statistics with known answers.

The statistics are checked on these, not on engine runs: a motion made up in closed form has exact means, standard
deviations, volume fractions and flow rates to recover.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from granval.comparison.velocities import wrap
from granval.trajectory import TrajectoryWriter


def write_motion(out: str | Path, time: np.ndarray, unwrapped: np.ndarray, *, radius, density: float = 2600.0,
                 fixed=None, box_lo=(0.0, 0.0, 0.0), box_hi=(0.0, 0.0, 0.0),
                 periodic=(False, False, False), attrs: dict | None = None) -> Path:
    """Store positions (F, N, 3) given unwrapped: wrapped into the box with image counts, as an engine writes them."""
    radius = np.asarray(radius, float)
    box_lo, box_hi = np.asarray(box_lo, float), np.asarray(box_hi, float)
    mass = density * (4.0 / 3.0) * np.pi * radius ** 3
    fixed = np.zeros(len(radius), bool) if fixed is None else np.asarray(fixed, bool)
    writer = TrajectoryWriter(out, radius=radius, mass=mass, fixed=fixed, box_lo=box_lo, box_hi=box_hi,
                              periodic=periodic, attrs=dict(engine="synthetic", **(attrs or {})))
    edges = np.where(box_hi > box_lo, box_hi - box_lo, 1.0)
    for k, t in enumerate(time):
        position = wrap(unwrapped[k], box_lo, box_hi, periodic)
        image = np.rint((unwrapped[k] - position) / edges).astype(np.int32)
        velocity = np.zeros_like(position)   # unused by the statistics: they take displacements
        writer.append(k, float(t), position=position, image=image, velocity=velocity,
                      angular_velocity=np.zeros_like(position), kinetic_energy=0.0)
    writer.close()
    return Path(out)
