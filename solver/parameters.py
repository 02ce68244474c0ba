"""Scene -> the plain numbers the kernels use: masses, damping coefficients (Eq. 10), collision time (Eq. 17), dt."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from granval.scene import Scene

# LIGGGHTS "no_history" with a huge gammat is the paper's static friction (../shared/notes/liggghts-3.8.md);
# the LIGGGHTS-equivalent variant uses the same number so both engines compute min(gammat m* |v_t|, mu |F_n|).
STATIC_GAMMAT = 1.0e10
INERTIA_FACTOR = 0.4  # I = 2/5 m R^2, solid sphere


def restitution_factor(e: float) -> float:
    """The factor of sqrt(m* k_n) in Eq. 10: eta_n = -2 ln e sqrt(m* k_n) / sqrt(pi^2 + ln^2 e)."""
    if e >= 1.0:
        return 0.0
    return -2.0 * math.log(e) / math.sqrt(math.pi ** 2 + math.log(e) ** 2)


def normal_damping(e: float, reduced_mass: float, k_n: float) -> float:
    """Eq. 10: the normal dashpot eta_n (N s/m) that gives restitution e for a pair of reduced mass m*."""
    return restitution_factor(e) * math.sqrt(reduced_mass * k_n)


def collision_time(e: float, reduced_mass: float, k_n: float) -> float:
    """Eq. 17: tau = sqrt((pi^2 + ln^2 e) m* / k_n)."""
    return math.sqrt((math.pi ** 2 + math.log(e) ** 2) * reduced_mass / k_n)


def particle_masses(scene: Scene) -> np.ndarray:
    r = scene.particles.radius
    return scene.material.density * 4.0 / 3.0 * math.pi * r ** 3


def smallest_reduced_mass(scene: Scene) -> float:
    """m* of the lightest pair that can meet: two free particles, or one against a wall (R = 0, infinite mass)."""
    mass = particle_masses(scene)[~scene.particles.fixed]
    lightest = np.sort(mass)
    candidates = [lightest[0]] if (scene.planes or scene.segments or scene.particles.fixed.any()) else []
    if len(lightest) >= 2:
        candidates.append(lightest[0] * lightest[1] / (lightest[0] + lightest[1]))
    return float(min(candidates)) if candidates else float(lightest[0])


@dataclass(frozen=True)
class TimeStep:
    dt: float
    collision_time: float       # tau of the smallest pair (Eq. 17)
    steps_per_frame: int
    frames: int                 # stored frames after the initial one
    total_steps: int


def time_step(scene: Scene) -> TimeStep:
    """dt = tau/N, lowered so that output_interval is a whole number of steps (exact frame rates, e.g. 30 fps)."""
    tau = collision_time(scene.material.restitution, smallest_reduced_mass(scene), scene.contact.normal_stiffness)
    dt_max = tau / scene.time.steps_per_collision
    interval = scene.time.output_interval
    steps_per_frame = max(1, math.ceil(interval / dt_max * (1.0 - 1e-12)))
    dt = interval / steps_per_frame
    frames = max(1, int(round(scene.time.duration / interval)))
    return TimeStep(dt=dt, collision_time=tau, steps_per_frame=steps_per_frame, frames=frames,
                    total_steps=frames * steps_per_frame)


@dataclass(frozen=True)
class ContactParameters:
    """Per species pair: index 0 particle-particle, 1 particle-wall (planes, segments, fixed particles).

    `damping_n`/`damping_t` hold what the variant needs: for "paper" the Eq. 10 factor (eta_n = f sqrt(m* k_n),
    computed per pair) and eta_t in N s/m; for "liggghts" gamman and gammat per unit reduced mass, as
    LIGGGHTS' fix property/global takes them (eta = m* gamma), from the mean particle's reduced mass.
    """
    k_n: float
    k_t: float
    friction: float
    damping_n: np.ndarray
    damping_t: np.ndarray

    def as_array(self) -> np.ndarray:
        return np.array([self.k_n, self.k_t, self.friction, *self.damping_n, *self.damping_t])


def contact_parameters(scene: Scene) -> ContactParameters:
    c, e = scene.contact, scene.material.restitution
    if c.variant == "paper":
        damping_n = np.array([restitution_factor(e)] * 2)
        damping_t = np.array([c.tangential_damping] * 2)
    else:
        damping_n, damping_t = liggghts_gammas(scene)
    return ContactParameters(k_n=c.normal_stiffness, k_t=c.tangential_stiffness, friction=scene.material.friction,
                             damping_n=damping_n, damping_t=damping_t)


def liggghts_gammas(scene: Scene) -> tuple[np.ndarray, np.ndarray]:
    """gamman, gammat (1/s) for the type pairs (particle, particle) and (particle, wall).

    LIGGGHTS takes one gamma per type pair and multiplies it by each pair's m*; we derive it from the mean free
    particle so that a pair of mean particles (or one against a wall) has exactly the scene's restitution.
    """
    c, e = scene.contact, scene.material.restitution
    mean_mass = float(particle_masses(scene)[~scene.particles.fixed].mean())
    reduced = np.array([mean_mass / 2.0, mean_mass])
    gamman = np.array([normal_damping(e, m, c.normal_stiffness) / m for m in reduced])
    if c.tangential == "static":
        gammat = np.array([STATIC_GAMMAT, STATIC_GAMMAT])
    else:
        gammat = c.tangential_damping / reduced
    return gamman, gammat
