"""The physics of a scene that both engines share: masses, the dashpot of Eq. 10, the collision time of Eq. 17,
the time step dt = tau/N and its stability limit, LIGGGHTS' per-type gammas, the time a bed must stay quiet.

Plain numbers from a Scene (the ground floor: no engine is imported here); the Numba engine lowers them into its
kernels' data (`solver/parameters.py`), the LIGGGHTS engine writes them into its deck (`liggghts_inputs/render.py`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from granval.schema import SceneError

if TYPE_CHECKING:
    from granval.scene import Scene

# LIGGGHTS "no_history" with a huge gammat is the paper's static friction (docs/liggghts.md);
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
    stability_limit: float = math.inf   # largest dt the integrator tolerates for the stiffest contact


# RK2 (Heun) has no stable dt for an undamped spring: |G|^2 = 1 + (w dt)^4 / 4 per step (docs/verification.md). Its
# bound is therefore one of energy gain: an undamped contact (pi / w long) may gain at most this fraction.
RK2_GAIN_PER_CONTACT = 0.05
# A train of impacts is harsher than one linear spring: each contact's onset and end err at random phase, and near
# w dt = 2 the errors are large enough to random-walk the energy away. Measured on an e = 1 bead rattling between two
# planes (400 bounces): it runs away above 0.6 of the damped bound (e = 0.9: above 0.8) and keeps its energy at 0.5.
# So Verlet is allowed half the single-contact bound; N = tau/dt >= 4 (the schema's floor) stays inside it.
VERLET_SAFETY = 0.5
# Steps beyond this would never finish (and overflow the kernels' step counters long before).
MAX_TOTAL_STEPS = 1e15


def verlet_bound(w: float, zeta: float) -> float:
    """Largest stable dt of velocity Verlet (central difference) for one damped spring of frequency w.

    dt_crit = (2 / w) (sqrt(1 + zeta^2) - zeta) (Belytschko's damped bound; zeta = 0 gives the familiar w dt < 2).
    The factor is below 1 for any damping, so the bound stays on the safe side of the undamped one.
    """
    return 2.0 / w * (math.sqrt(1.0 + zeta * zeta) - zeta)


def rk2_bound(w: float) -> float:
    """Largest dt at which one undamped contact gains at most RK2_GAIN_PER_CONTACT of its energy under Heun.

    Energy per step grows by 1 + y^4/4 (y = w dt) and a contact lasts pi/y steps, so the gain is
    (1 + y^4/4)^(pi/y) - 1 (about pi y^3 / 4); solved for y by bisection. Damping only helps, so w is undamped.
    """
    target = math.log1p(RK2_GAIN_PER_CONTACT)
    lo, hi = 0.0, 2.0
    for _ in range(100):
        y = 0.5 * (lo + hi)
        if math.pi / y * math.log1p(y ** 4 / 4.0) > target:
            hi = y
        else:
            lo = y
    return lo / w


def stability_limit(scene: Scene) -> tuple[float, str]:
    """(dt limit, how it was derived) for the stiffest single contact of the scene.

    The stiffest contact is the smallest pair (walls and fixed particles count as infinite-mass partners):
    normal mode w_n = sqrt(k_n / m*), damping ratio zeta_n = eta_n / (2 sqrt(m* k_n)) from Eq. 10. With history
    friction the sticking tangential mode runs at w_t = sqrt(3.5 kappa) w_n, kappa = k_t / k_n (the spring sees
    1/m* + R_i^2/I_i + R_j^2/I_j = 3.5/m*), damping ratio eta_t / (2 sqrt(k_t m* / 3.5)). Verlet: VERLET_SAFETY
    times the damped bound of each mode; RK2: `rk2_bound`. Dense packings have higher eigenfrequencies (docs/verification.md): this is
    a necessary limit, not a sufficient one.
    """
    c = scene.contact
    m_star = smallest_reduced_mass(scene)
    w_n = math.sqrt(c.normal_stiffness / m_star)
    zeta_n = 0.5 * restitution_factor(scene.material.restitution)
    modes = [("normal", w_n, zeta_n)]
    if c.tangential == "history" and scene.material.friction > 0.0:
        w_t = math.sqrt(3.5 * c.tangential_stiffness / c.normal_stiffness) * w_n
        zeta_t = c.tangential_damping / (2.0 * math.sqrt(c.tangential_stiffness * m_star / 3.5))
        modes.append(("sticking tangential", w_t, zeta_t))
    rk2 = scene.time.integrator == "rk2"
    limits = [(rk2_bound(w) if rk2 else VERLET_SAFETY * verlet_bound(w, zeta), name, w, zeta)
              for name, w, zeta in modes]
    limit, name, w, zeta = min(limits)
    if rk2:
        how = (f"RK2 (Heun) for the {name} mode of the smallest pair, w = {w:.4g} rad/s (m* = {m_star:.4g} kg): "
               f"w dt <= {limit * w:.3f}, where one undamped contact gains {100 * RK2_GAIN_PER_CONTACT:g} % energy")
    else:
        how = (f"velocity Verlet for the {name} mode of the smallest pair, w = {w:.4g} rad/s "
               f"(m* = {m_star:.4g} kg), damping ratio {zeta:.3f}: dt <= {VERLET_SAFETY:g} x 2/w "
               "(sqrt(1 + zeta^2) - zeta), the single-contact bound halved for trains of impacts")
    return limit, how


def time_step(scene: Scene) -> TimeStep:
    """dt = tau/N (or `[time] dt`), lowered so that output_interval is a whole number of steps (exact frame rates).

    An explicit dt above `stability_limit` is refused (SceneError naming `[time] dt`, the value and the limit);
    so is an automatic tau/N that a stiff tangential spring makes unstable under Verlet.
    """
    m_star = smallest_reduced_mass(scene)
    tau = collision_time(scene.material.restitution, m_star, scene.contact.normal_stiffness)
    limit, how = stability_limit(scene) if m_star > 0.0 else (0.0, "")
    if not (math.isfinite(tau) and tau > 0.0 and math.isfinite(limit) and limit > 0.0):
        raise SceneError(f"{scene.source}: the collision time tau (Eq. 17) is {tau!r} s for m* = {m_star!r} kg: "
                         "[material] density, [[particles]] radius and [contact] normal_stiffness give no usable "
                         "time step")
    if scene.time.dt is not None:
        dt_max = scene.time.dt
        if dt_max > limit:
            raise SceneError(f"{scene.source}: [time] dt = {dt_max:g} s is above the stability limit "
                             f"{limit:.4g} s of {how}; use dt <= {limit:.4g} s or drop dt for tau/N "
                             f"= {tau / scene.time.steps_per_collision:.4g} s")
    else:
        dt_max = tau / scene.time.steps_per_collision
        if scene.time.integrator == "verlet" and dt_max > limit:
            raise SceneError(f"{scene.source}: [time] steps_per_collision = {scene.time.steps_per_collision:g} "
                             f"gives dt = {dt_max:.4g} s, above the stability limit {limit:.4g} s of {how}; "
                             f"raise steps_per_collision to >= {math.ceil(tau / limit)} or lower "
                             "[contact] tangential_stiffness")
    interval = scene.time.output_interval
    steps_per_frame = max(1, math.ceil(interval / dt_max * (1.0 - 1e-12)))
    dt = interval / steps_per_frame
    frames = max(1, int(round(scene.time.duration / interval)))
    if frames * steps_per_frame > MAX_TOTAL_STEPS:
        raise SceneError(f"{scene.source}: [time] duration = {scene.time.duration:g} s needs "
                         f"{frames * steps_per_frame:.3g} steps of {dt:.3g} s; more than {MAX_TOTAL_STEPS:g} "
                         "would never finish")
    return TimeStep(dt=dt, collision_time=tau, steps_per_frame=steps_per_frame, frames=frames,
                    total_steps=frames * steps_per_frame, stability_limit=limit)


# "staticcap": the fraction of a contact's slip that its capped friction may take away in one step. Alone, a
# contact is stable under Verlet (with the paper's predicted velocity) for a fraction under 1, but a bead's sticking
# contacts add their rates: 1/2 still chatters in a settled bed, 1/4 closes its budget at second order
# (measured: docs/verification-benchmarks.md)
CAPPED_FRACTION = 0.25


def capped_friction_rate(scene: Scene) -> float:
    """"staticcap"'s rate per unit m* (1/s): F_t = -min(mu |F_n|, m* rate |v_t|) t with m* rate = f m_t / dt,
    m_t = 2/7 m* the tangential effective mass of two solid spheres with levers R (1/m_t = 1/m_i + 1/m_j + R_i^2/I_i
    + R_j^2/I_j = 3.5/m*; a wall or fixed bead has neither mass nor spin, and m* = m_i), f = CAPPED_FRACTION."""
    return CAPPED_FRACTION * (1.0 / 3.5) / time_step(scene).dt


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


def lammps_gammas(scene: Scene) -> tuple[np.ndarray, np.ndarray]:
    """gamman, gammat (1/s) of LAMMPS' gran/hooke(/history) and wall/gran for (free, free) and (free, frozen or
    wall): the same rates per unit m* as LIGGGHTS' (`liggghts_gammas`), LAMMPS multiplying them by m* alike."""
    return liggghts_gammas(scene)


def rest_frames(scene: Scene) -> int:
    """Consecutive frames the fastest free bead must stay below rest_speed: spanning at least sqrt(2 D / g), the
    time a bead starting to fall (off an edge, into a gap) needs to drop one diameter, by when it moves at
    sqrt(2 g D) (0.24 m/s for 3 mm beads), far above rest_speed. So no bead that is on its way is missed."""
    g = float(np.linalg.norm(scene.gravity))
    free = ~scene.particles.fixed
    diameter = 2.0 * float(scene.particles.radius[free].mean())
    hold = math.sqrt(2.0 * diameter / g) if g > 0 else 0.0
    return 1 + max(1, math.ceil(hold / scene.time.output_interval - 1e-9))
