"""Oblique sphere-plane impacts against rigid-body and linear-spring closed forms (docs/verification.md).

Plane y = 0, sphere incident with velocity (V_t, -V_n, 0) and no spin; K = m R^2 / I = 5/2. The contact point of
the sphere slides with v_x + R w_z.
"""
import math

import pytest

from granval.physics import collision_time
from scene_text import scene_toml

R = 0.0015
MASS = 2600.0 * 4.0 / 3.0 * math.pi * R ** 3
K = 2.5
K_N = 1.0e5


def impact(v_t, v_n, *, tangential, e=0.97, mu=0.092, kappa=2 / 7, variant="paper", n=50):
    tau = collision_time(e, MASS, K_N)
    gap = 0.5 * v_n * tau / n
    return scene_toml(particles=[dict(position=(0, R + gap, 0), velocity=(v_t, -v_n, 0))],
                      planes=[((0, 0, 0), (0, 1, 0))], restitution=e, friction=mu, tangential=tangential,
                      tangential_stiffness=kappa * K_N, variant=variant, steps_per_collision=n,
                      duration=1.6 * tau, output_interval=tau / n)


def rebound(traj):
    vx, vy, _ = traj.velocity[-1, 0]
    wz = traj.angular_velocity[-1, 0, 2]
    return vx, vy, wz, vx + R * wz


@pytest.mark.parametrize("variant", ["paper", "liggghts"])
@pytest.mark.parametrize("e", [0.7, 0.97, 1.0])
def test_static_friction_gross_sliding(run_numba, variant, e):
    """|V_t| >= mu (1+e)(1+K) V_n: v_x' = v_x - mu (1+e) V_n and w' = (5/2) mu (1+e) V_n / R."""
    mu, v_n, v_t = 0.092, 1.0, 1.0
    assert v_t >= mu * (1 + e) * (1 + K) * v_n
    vx, vy, wz, _ = rebound(run_numba(impact(v_t, v_n, tangential="static", e=e, mu=mu, variant=variant)))
    e_measured = vy / v_n
    rigid = v_t - mu * (1 + e_measured) * v_n
    if e < 0.9:
        # The unclipped normal force turns tensile at the end of a damped contact and mu |F_n| still brakes:
        # a little more friction impulse than the rigid-body theory, which has no tensile phase.
        assert rigid * (1 - 1e-2) < vx < rigid
        return
    assert vx == pytest.approx(rigid, rel=2e-3)
    # the LIGGGHTS lever arm is R - d/2, so its spin is a little larger than the rigid-body value
    assert -wz == pytest.approx(2.5 * mu * (1 + e_measured) * v_n / R, rel=2e-3 if variant == "paper" else 1e-2)


def test_static_friction_slip_stops_and_rolls_out_at_five_sevenths(run_numba):
    """Below the gross-sliding limit slip stops during the contact: e_t = v_x'/v_x = 5/7, contact point at rest."""
    v_t, v_n = 0.2, 1.0
    vx, _, _, slide = rebound(run_numba(impact(v_t, v_n, tangential="static", n=200)))
    assert vx / v_t == pytest.approx(5 / 7, rel=0.01)
    assert abs(slide) < 0.01 * v_t


def psi2_expected(psi1, kappa):
    """Psi2 for the two closed-form regimes of the linear spring with a Coulomb cap (e = 1, no dashpot)."""
    omega2 = kappa * (1 + K)
    if psi1 >= max(1.0, 2 * omega2 - 1):          # gross sliding for the whole contact
        return psi1 - 2 * omega2
    assert kappa == pytest.approx(2 / 7) and psi1 <= 1.0  # kappa = 2/7, sticking: full reversal
    return -psi1


@pytest.mark.parametrize("kappa,v_t", [(2 / 7, 1.0), (2 / 7, 0.5), (1.0, 1.0), (2 / 7, 0.2), (2 / 7, 0.05)])
def test_history_spring_regimes(run_numba, kappa, v_t):
    """Psi = kappa V_t / (mu V_n); gross sliding: Psi2 = Psi1 - 2 Omega^2; kappa = 2/7 sticking: Psi2 = -Psi1."""
    mu, v_n = 0.092, 1.0
    psi1 = kappa * v_t / (mu * v_n)
    psi2 = psi2_expected(psi1, kappa)
    vx, vy, wz, slide = rebound(run_numba(impact(v_t, v_n, tangential="history", e=1.0, mu=mu, kappa=kappa)))
    assert vy == pytest.approx(v_n, rel=1e-3)
    assert slide == pytest.approx(psi2 * mu * v_n / kappa, abs=0.01 * v_t)
    e_t = 1 + (psi2 / psi1 - 1) / (1 + K)
    assert vx == pytest.approx(e_t * v_t, abs=0.005 * v_t)
    # centre of mass and spin share the tangential impulse as 1 : K
    assert R * wz == pytest.approx(K * (vx - v_t), abs=0.005 * v_t)


@pytest.mark.parametrize("tangential", ["static", "history"])
@pytest.mark.parametrize("variant", ["paper", "liggghts"])
def test_sliding_sphere_ends_rolling_at_five_sevenths(run_numba, tangential, variant):
    """A sphere launched sliding on the floor under gravity ends rolling at 5/7 v0 (catches rotation sign errors)."""
    v0, mu, g = 0.5, 0.092, 9.81
    sag = MASS * g / K_N
    slip_time = 2 * v0 / (7 * mu * g)
    text = scene_toml(particles=[dict(position=(0, R - sag, 0), velocity=(v0, 0, 0))],
                      planes=[((0, 0, 0), (0, 1, 0))], friction=mu, tangential=tangential, variant=variant,
                      gravity=(0, -g, 0), duration=1.5 * slip_time, output_interval=slip_time / 20)
    traj = run_numba(text)
    vx, _, wz, slide = rebound(traj)
    assert vx == pytest.approx(5 / 7 * v0, rel=0.01)
    assert abs(slide) < 1e-3 * v0  # chatter of the static model at v_t -> 0 stays bounded
    # while sliding, the friction decelerates at mu g
    k = 5
    assert traj.velocity[k, 0, 0] == pytest.approx(v0 - mu * g * traj.time[k], rel=0.01)
