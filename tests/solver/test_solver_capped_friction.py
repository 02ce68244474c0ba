"""The "staticcap" tangential model: Eq. 16 with its impulse capped at what stops a quarter of the slip within a step
(solver/laws.py `capped_friction`), a named variant that changes the paper's discrete model, measured against
Eq. 16 as the paper writes it (docs/verification-benchmarks.md, section 1).

- A bead launched sliding on a floor: while it slides faster than the cap it is Eq. 16 bit for bit; once the slip
  has stopped it rolls at exactly 5/7 of its speed with its contact point at rest, where Eq. 16's contact chatters
  and creeps at O(mu g dt).
- Its energy budget closes at second order under Verlet, as the history model's, where Eq. 16's closes at first,
  in a bed of several contacts a bead too.
- What it changes: a sticking contact that carries a steady tangential force (a bead rolling down an incline) does
  so by creeping at F_t dt / (f m_t), first order in dt, as Eq. 16's chatter creeps.
- Adding it left the paper's static law bit for bit as it was: digests of static runs recorded from the code before
  the variant existed.
"""
import hashlib
import math

import numpy as np
import pytest

from energy_scenes import SCENES
from granval.physics import CAPPED_FRACTION, time_step
from granval.scene import parse_scene
from granval.solver.engine import advance, build_model, initial_state
from scene_text import scene_toml
from test_solver_energy_budget import residual

R = 0.0015
K_N = 2.0e3
MASS = 2600.0 * 4.0 / 3.0 * math.pi * R ** 3
G = 9.81
V0, MU = 0.1, 0.3


def rolling(tangential: str, integrator: str) -> str:
    """One bead resting on the floor y = 0 (at its equilibrium overlap), launched at V0 along x without spin: its
    contact point slides until (rigid-body theory) t = V0 / (3.5 mu g), then it rolls at 5/7 V0."""
    overlap = MASS * G / K_N
    return scene_toml(particles=[dict(position=(0.0, R - overlap, 0.0), velocity=(V0, 0.0, 0.0))],
                      planes=[((0, 0, 0), (0, 1, 0))], gravity=(0.0, -G, 0.0), restitution=0.7, friction=MU,
                      normal_stiffness=K_N, tangential=tangential, integrator=integrator, steps_per_collision=50,
                      duration=0.04, output_interval=0.0005)


@pytest.mark.parametrize("integrator", ["verlet", "rk2"])
def test_capped_friction_is_eq16_while_sliding_and_sticks_without_chatter(run_numba, integrator):
    static, capped = (run_numba(rolling(t, integrator)) for t in ("static", "staticcap"))
    t = np.asarray(static.time) - static.time[0]
    slide_ends = V0 / (3.5 * MU * G)
    sliding = t < 0.9 * slide_ends  # the slip is still far above the cap's speed 7 mu g dt (1.7e-4 m/s)
    assert sliding.sum() >= 15
    for a, b in ((static.position, capped.position), (static.velocity, capped.velocity),
                 (static.angular_velocity, capped.angular_velocity)):
        assert np.array_equal(np.asarray(a)[sliding], np.asarray(b)[sliding])
    rolls = t > 1.5 * slide_ends
    slip = {name: np.asarray(traj.velocity)[:, 0, 0] + R * np.asarray(traj.angular_velocity)[:, 0, 2]
            for name, traj in (("static", static), ("capped", capped))}
    # Eq. 16: the force flips every step, the contact point creeps (measured 5.0e-5 m/s, about 2 mu g dt)
    assert np.abs(slip["static"][rolls]).min() > 1e-5
    # capped: at rest, and the bead rolls at the rigid-body 5/7 V0
    assert np.abs(slip["capped"][rolls]).max() < 1e-12
    np.testing.assert_allclose(np.asarray(capped.velocity)[rolls, 0, 0], 5.0 / 7.0 * V0, rtol=1e-12)


def test_a_contact_that_carries_a_steady_force_creeps_at_first_order(run_numba):
    """What the variant changes physically: a dashpot holds a force only while it slips. A bead rolling from rest
    down a plane tilted 20 deg sticks with F_t = 2/7 m g sin 20 (< mu |F_n|), which the capped law carries at the
    slip F_t dt / (f m_t) = g sin 20 dt / f, first order in dt (measured at N = 50: 1.1e-4 m/s, its speed 3.4e-4
    fast; Eq. 16's chatter creeps at 5.3e-5 m/s, 1.9e-4 fast)."""
    theta = math.radians(20.0)
    overlap = MASS * G * math.cos(theta) / K_N
    text = scene_toml(particles=[dict(position=(0.0, R - overlap, 0.0))], planes=[((0, 0, 0), (0, 1, 0))],
                      gravity=(G * math.sin(theta), -G * math.cos(theta), 0.0), restitution=0.7, friction=MU,
                      normal_stiffness=K_N, tangential="staticcap", steps_per_collision=50, duration=0.04,
                      output_interval=0.001)
    traj = run_numba(text)
    dt = time_step(parse_scene(text)).dt
    slip = np.asarray(traj.velocity)[-1, 0, 0] + R * np.asarray(traj.angular_velocity)[-1, 0, 2]
    assert slip == pytest.approx(G * math.sin(theta) * dt / CAPPED_FRACTION, rel=0.02)


@pytest.mark.parametrize("integrator", ["verlet", "rk2"])
@pytest.mark.parametrize("scene", list(SCENES))
def test_capped_budget_closes_at_second_order(run_numba, scene, integrator):
    """The test scenes of the budget (mu = 0.3, e = 0.7). At N = 100 Eq. 16 leaves 1.2e-2 - 1.5e-2 (Verlet) and
    5.8e-3 - 7.3e-3 (RK2), halving with N; the capped law (measured) 1.4e-4 - 1.7e-4, quartering with N, and
    1.5e-5 - 3.7e-5. RK2's stays under 2e-4 from N = 25 on without a clean order (within the history model's
    RK2 residual at N = 100, 2.5e-5 - 5.7e-5), so RK2 is held to its size."""
    residuals = []
    for n in (25, 50, 100):
        traj = run_numba(SCENES[scene](tangential="staticcap", integrator=integrator, steps_per_collision=n,
                                       restitution=0.7, friction=0.3))
        assert traj.observables["dissipated_energy"][-1] > 0.0
        assert np.all(np.diff(traj.observables["dissipated_energy"]) >= 0.0)
        residuals.append(residual(traj))
    print(scene, integrator, residuals)
    if integrator == "verlet":
        assert residuals[2] < 4e-4, residuals
        assert residuals[0] / residuals[1] > 0.7 * 4 and residuals[1] / residuals[2] > 0.7 * 4, residuals
    else:
        assert max(residuals) < 4e-4 and residuals[2] < 1e-4, residuals


def settled_bed(**kw) -> str:
    """48 beads (R +- 10 %) dropped between two walls onto a floor, periodic in z, mu = 0.5, e = 0.7: a bed whose
    beads end with several sticking contacts each, each contact's cap assuming the others fixed."""
    rng = np.random.default_rng(11)
    parts = [dict(position=(-0.0075 + 0.0043 * i + 4e-4 * rng.uniform(), 0.003 + 0.0036 * j,
                            0.0022 + 0.0045 * ((i + j) % 2) + 3e-4 * rng.uniform()),
                  velocity=tuple(rng.uniform(-0.05, 0.05, 3)), radius=R * (1 + 0.1 * rng.uniform()))
             for i in range(4) for j in range(12)]
    return scene_toml(particles=parts, planes=[((-0.0105, 0, 0), (1, 0, 0)), ((0.0105, 0, 0), (-1, 0, 0)),
                                               ((0, 0, 0), (0, 1, 0))],
                      box=((-0.011, -0.001, 0.0), (0.011, 0.06, 0.009), (False, False, True)),
                      gravity=(0.0, -G, 0.0), duration=0.25, output_interval=0.005, normal_stiffness=K_N,
                      restitution=0.7, friction=0.5, **kw)


def test_a_bed_of_several_contacts_a_bead_does_not_chatter(run_numba):
    """The caps of a bead's contacts add: at a fraction 1/2 this bed's budget still closes at about first order
    (1.9e-2, 6.6e-3, 2.6e-3 at N = 25, 50, 100), at 1/4 at second (3.7e-3, 9.3e-4, 2.3e-4; Eq. 16: 0.18, 0.10,
    5.3e-2)."""
    residuals = [residual(run_numba(settled_bed(tangential="staticcap", steps_per_collision=n)))
                 for n in (25, 50, 100)]
    print(residuals)
    assert residuals[2] < 5e-4, residuals
    assert residuals[0] / residuals[1] > 0.7 * 4 and residuals[1] / residuals[2] > 0.7 * 4, residuals


# SHA-256 of (x, v, w, budget) after 2000 steps at N = 25 of the settling bed (tests/energy_scenes.py, mu = 0.3,
# e = 0.7), recorded with the solver as it was before "staticcap" existed (commit b724904): the static law's bits
STATIC_DIGESTS = {
    ("verlet", "paper"): "d93a06c95f1c42615f8158c81639835ce90de87a498add563e0676f0104d721d",
    ("rk2", "paper"): "a0b8fdc79d4ea918bfb7d23e3971d9c0a92912201e0ce330b6601d1bcfcc6148",
    ("verlet", "liggghts"): "cd028a55101b092a40b4d977e6e13235c333c852779b1f9adf96027fb7045b00",
}


def static_digest(integrator: str, variant: str) -> str:
    model = build_model(parse_scene(SCENES["settling bed"](tangential="static", integrator=integrator,
                                                           variant=variant, steps_per_collision=25,
                                                           restitution=0.7, friction=0.3)))
    state = initial_state(model)
    advance(model, state, 2000)
    h = hashlib.sha256()
    for a in (state.x, state.v, state.w, state.budget):
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()


@pytest.mark.parametrize("integrator, variant", list(STATIC_DIGESTS))
def test_static_law_is_bit_for_bit_as_before_the_variant(integrator, variant):
    assert static_digest(integrator, variant) == STATIC_DIGESTS[integrator, variant]
