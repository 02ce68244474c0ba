"""The Numba engine's contact parameters: the engine-neutral numbers of `granval.physics` per species pair, as the
kernels take them (`ContactParameters.as_law`: the named scalars of `data.Law`)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from granval.physics import capped_friction_rate, lammps_gammas, liggghts_gammas, restitution_factor
from granval.scene import Scene


@dataclass(frozen=True)
class ContactParameters:
    """Per species pair: index 0 particle-particle, 1 particle-wall (planes, segments, fixed particles).

    `damping_n`/`damping_t` hold what the variant needs: for "paper" the Eq. 10 factor (eta_n = f sqrt(m* k_n),
    computed per pair) and eta_t in N s/m; for "liggghts" and "lammps" gamman and gammat per unit reduced mass, as
    LIGGGHTS' fix property/global takes them (eta = m* gamma), from the mean particle's reduced mass; for
    "staticcap" `damping_t` is its cap's rate per unit m* (`physics.capped_friction_rate`), whatever the variant.
    """
    k_n: float
    k_t: float
    friction: float
    damping_n: np.ndarray
    damping_t: np.ndarray

    def as_law(self):
        """The kernels' named scalars (`data.Law`)."""
        from .data import Law
        return Law(float(self.k_n), float(self.k_t), float(self.friction), float(self.damping_n[0]),
                   float(self.damping_n[1]), float(self.damping_t[0]), float(self.damping_t[1]))


def contact_parameters(scene: Scene) -> ContactParameters:
    c, e = scene.contact, scene.material.restitution
    if c.variant == "paper":
        damping_n = np.array([restitution_factor(e)] * 2)
        damping_t = np.array([c.tangential_damping] * 2)
    elif c.variant == "lammps":
        damping_n, damping_t = lammps_gammas(scene)
    else:
        damping_n, damping_t = liggghts_gammas(scene)
    if c.tangential == "staticcap":  # its cap's rate, in the place of the static law's gammat (`laws.capped_friction`)
        damping_t = np.array([capped_friction_rate(scene)] * 2)
    return ContactParameters(k_n=c.normal_stiffness, k_t=c.tangential_stiffness, friction=scene.material.friction,
                             damping_n=damping_n, damping_t=damping_t)
