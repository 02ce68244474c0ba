"""The automatic RK2 time step against RK2's bound (granval/physics.rk2_bound, docs/verification-benchmarks.md).

Heun has no stable dt for an undamped spring: each step multiplies its energy by 1 + (w dt)^4 / 4, so the bound is
one of energy gain: at dt = rk2_bound(w) one undamped contact gains RK2_GAIN_PER_CONTACT (5 %). Checked here on a
sphere bouncing once off a plane (e = 1, no friction): at the bound, below it (the automatic dt of N = 50), and
the N at which the automatic dt crosses it.
"""
import math

import pytest

from granval.scene import parse_scene
from granval.physics import RK2_GAIN_PER_CONTACT, rk2_bound, stability_limit, time_step
from scene_text import scene_toml

R, K_N, V = 0.0015, 1.0e4, 0.3


def bounce(**time) -> str:
    return scene_toml(particles=[dict(position=(0.0, R + 1e-6, 0.0), velocity=(0.0, -V, 0.0), radius=R)],
                      planes=[((0.0, 0.0, 0.0), (0.0, 1.0, 0.0))], restitution=1.0, friction=0.0,
                      normal_stiffness=K_N, integrator="rk2", duration=6e-4, output_interval=6e-4, **time)


def gain(run_numba, text) -> float:
    traj = run_numba(text)
    assert traj.velocity[-1][0, 1] > 0.0  # the contact is over
    return traj.kinetic_energy[-1] / traj.kinetic_energy[0] - 1.0


def test_the_limit_is_rk2s_bound_of_the_contact():
    scene = parse_scene(bounce())
    mass = scene.material.density * 4 / 3 * math.pi * R ** 3
    limit, how = stability_limit(scene)
    assert limit == pytest.approx(rk2_bound(math.sqrt(K_N / mass)), rel=1e-12) and "RK2" in how
    y = limit * math.sqrt(K_N / mass)
    assert (1 + y ** 4 / 4) ** (math.pi / y) - 1 == pytest.approx(RK2_GAIN_PER_CONTACT, rel=1e-6)


def test_one_contact_gains_what_the_bound_allows(run_numba):
    scene = parse_scene(bounce())
    limit = time_step(scene).stability_limit
    tau = time_step(scene).collision_time
    at_bound = gain(run_numba, bounce(steps_per_collision=tau / limit))
    # the bound is safe and not loose: a contact at it gains a little less than the bound's 5 % (3.5 %: its onset
    # and end fall inside steps, and the estimate counts whole oscillation steps)
    assert 0.5 * RK2_GAIN_PER_CONTACT < at_bound <= RK2_GAIN_PER_CONTACT
    # the automatic dt of N = 50 is far inside: Heun's gain there (pi y^3 / 4 = 2e-4) is below the onset and end
    # errors of the contact (O(1/N^2)): the energy after one contact is within 1e-3
    automatic = time_step(parse_scene(bounce(steps_per_collision=50)))
    assert automatic.dt < 0.2 * limit
    assert abs(gain(run_numba, bounce(steps_per_collision=50))) < 1e-3
    # the N where the automatic dt crosses the bound: above it the contact gains more than the bound allows
    n_cross = tau / limit
    assert gain(run_numba, bounce(steps_per_collision=0.8 * n_cross)) > RK2_GAIN_PER_CONTACT
    assert gain(run_numba, bounce(steps_per_collision=1.25 * n_cross)) < RK2_GAIN_PER_CONTACT
