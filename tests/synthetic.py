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


def lattice_drain(out: str | Path, *, h0: float = 0.4, hc: float = 0.15, speed: float = 0.045, duration: float = 8.0,
                  interval: float = 1 / 30, diameter: float = 3e-3, across: tuple[int, int] = (8, 3),
                  cap: int = 2, spread: bool = False, attrs: dict | None = None) -> Path:
    """A draining bed of known surface and top: a simple cubic lattice of beads (spacing one diameter D, `across`
    beads in x and z) whose top bead plane stands D / 2 below H(t), capped by `cap` planes a quarter as dense,
    sinking as one through the slit y = 0 at `speed` while H is above hc and at speed * H / hc below it. Its
    half-fraction surface (layers 1 D thick) lies 2 D / 3 above the centre of the layer holding the top dense plane
    (the fraction falls from the bulk to a quarter of it), H + D / 6 on average over the layers' alignment; its
    highest bead top stands at H + cap D. `spread`: each plane's beads spread evenly over one D in y, so that they
    pass the slit one by one (a smooth rate) rather than a plane at a time."""
    t = np.arange(int(round(duration / interval)) + 1) * interval
    h = np.empty_like(t)
    h[0] = h0
    for k in range(1, len(t)):  # dH/dt = -s(H), integrated finely
        x = h[k - 1]
        for _ in range(100):
            x -= interval / 100 * speed * min(1.0, x / hc)
        h[k] = x
    nx, nz = across
    gx, gz = np.meshgrid((np.arange(nx) + 0.5) * diameter, (np.arange(nz) + 0.5) * diameter, indexing="ij")
    gx, gz = gx.ravel(), gz.ravel()
    planes = int(h0 / diameter)
    y, x, z = [], [], []
    for j in range(planes):   # down from the top, the lowest plane within D of the slit
        y.append(np.full(len(gx), h0 - (j + 0.5) * diameter)), x.append(gx), z.append(gz)
    sparse = slice(0, None, 4)
    for j in range(cap):
        y.append(np.full(len(gx[sparse]), h0 + (j + 0.5) * diameter)), x.append(gx[sparse]), z.append(gz[sparse])
    if spread:
        y = [row + ((np.arange(len(row)) + 0.5) / len(row) - 0.5) * diameter for row in y]
    y0, x0, z0 = np.concatenate(y), np.concatenate(x), np.concatenate(z)
    pos = np.zeros((len(t), len(y0), 3))
    pos[..., 0], pos[..., 2] = x0, z0
    pos[..., 1] = y0[None, :] - (h0 - h)[:, None]
    return write_motion(out, t, pos, radius=np.full(len(y0), 0.5 * diameter), attrs=attrs)
