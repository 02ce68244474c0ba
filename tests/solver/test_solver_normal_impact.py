"""Normal impacts against closed forms (docs/verification.md): restitution e and contact time tau."""
import math

import numpy as np
import pytest

from granval.physics import collision_time
from scene_text import scene_toml

R = 0.0015
DENSITY = 2600.0
K_N = 1.0e5
MASS = DENSITY * 4.0 / 3.0 * math.pi * R ** 3


def plane_impact(e, variant, integrator="verlet", speed=1.0, n=50):
    # The gap closes half a step before a step: a contact that starts at a random phase of the step errs by
    # O(dt) at its onset with random sign, this phase errs by nothing (midpoint rule), so the law shows.
    tau = collision_time(e, MASS, K_N)
    gap = 0.5 * speed * tau / n
    return scene_toml(particles=[dict(position=(0, R + gap, 0), velocity=(0, -speed, 0))],
                      planes=[((0, 0, 0), (0, 1, 0))], restitution=e, friction=0.0, tangential="none",
                      variant=variant, integrator=integrator, steps_per_collision=n,
                      duration=1.5 * tau, output_interval=tau / n)


def contact_time(t, overlap):
    """Time between the overlap turning positive and returning to zero (linear interpolation at both ends)."""
    def crossing(k):
        return t[k - 1] + (t[k] - t[k - 1]) * overlap[k - 1] / (overlap[k - 1] - overlap[k])
    begin = int(np.argmax(overlap > 0.0))
    end = begin + int(np.argmax(overlap[begin:] <= 0.0))
    return crossing(end) - crossing(begin)


@pytest.mark.parametrize("e", [0.5, 0.7, 0.9, 0.97, 1.0])
@pytest.mark.parametrize("variant,integrator,tol_e", [("paper", "verlet", 2e-3), ("paper", "rk2", 2e-3),
                                                       ("liggghts", "verlet", 2e-2)])
def test_restitution_and_contact_time_against_a_plane(run_numba, e, variant, integrator, tol_e):
    traj = run_numba(plane_impact(e, variant, integrator))
    rebound = traj.velocity[-1, 0, 1]
    assert rebound / 1.0 == pytest.approx(e, rel=tol_e)
    overlap = R - traj.position[:, 0, 1]
    t_c = contact_time(traj.time, overlap)
    assert t_c == pytest.approx(collision_time(e, MASS, K_N), rel=0.02)


def test_half_step_dashpot_error_is_the_documented_one(run_numba):
    """LIGGGHTS' dashpot sees Verlet's half-step velocity: about 1.5 % low at e = 0.5, N = 50; ours predicts it away."""
    low = run_numba(plane_impact(0.5, "liggghts")).velocity[-1, 0, 1] / 0.5
    ours = run_numba(plane_impact(0.5, "paper")).velocity[-1, 0, 1] / 0.5
    assert 0.005 < 1.0 - low < 0.03
    assert abs(1.0 - ours) < 0.3 * (1.0 - low)


@pytest.mark.parametrize("e", [0.6, 0.9, 0.97])
@pytest.mark.parametrize("radii", [(R, R), (R, 0.6 * R)])
def test_restitution_and_contact_time_between_two_spheres(run_numba, e, radii):
    r1, r2 = radii
    m1, m2 = (DENSITY * 4 / 3 * math.pi * r ** 3 for r in radii)
    reduced = m1 * m2 / (m1 + m2)
    tau = collision_time(e, reduced, K_N)
    # equal and opposite momenta, touching at t = 0
    v1 = 0.5
    v2 = -v1 * m1 / m2
    gap = 0.5 * (v1 - v2) * tau / 50
    text = scene_toml(particles=[dict(position=(0, 0, 0), velocity=(v1, 0, 0), radius=r1),
                                 dict(position=(r1 + r2 + gap, 0, 0), velocity=(v2, 0, 0), radius=r2)],
                      restitution=e, friction=0.0, tangential="none", duration=1.5 * tau, output_interval=tau / 50)
    traj = run_numba(text)
    approach = v1 - v2
    separation = traj.velocity[-1, 1, 0] - traj.velocity[-1, 0, 0]
    assert separation / approach == pytest.approx(e, rel=2e-3)
    overlap = r1 + r2 - (traj.position[:, 1, 0] - traj.position[:, 0, 0])
    assert contact_time(traj.time, overlap) == pytest.approx(tau, rel=0.02)
    momentum = traj.velocity[:, :, 0] @ traj.mass
    np.testing.assert_allclose(momentum, 0.0, atol=1e-14 * m1 * abs(v1))


def test_time_step_comes_from_the_smallest_pair():
    from granval.scene import parse_scene
    from granval.physics import time_step
    text = scene_toml(particles=[dict(position=(0, 0.01, 0), radius=R), dict(position=(0.01, 0.01, 0), radius=R / 2),
                                 dict(position=(0.02, 0.01, 0), radius=R / 2)],
                      planes=[((0, 0, 0), (0, 1, 0))], output_interval=1e-6, duration=1e-5)
    ts = time_step(parse_scene(text))
    small = DENSITY * 4 / 3 * math.pi * (R / 2) ** 3
    dt_max = collision_time(0.97, small / 2, K_N) / 50
    assert ts.dt <= dt_max
    assert ts.steps_per_frame == math.ceil(1e-6 / dt_max)  # the largest dt that fits whole steps in a frame
    assert ts.steps_per_frame * ts.dt == pytest.approx(1e-6, rel=1e-12)


@pytest.mark.parametrize("direction", [(1.0, 0.0, 0.0), (1.0, 1.0, 1.0), (0.3, -0.8, 0.5)])
def test_head_on_impact_with_static_friction_along_any_axis_keeps_e(direction):
    """Eq. 16 is discontinuous at v_t = 0: a head-on impact whose normal carries round-off must see no friction
    (a sliding speed of 1e-16 m/s once gave the full mu |F_n| along the normal: e = 0.94 instead of 0.97)."""
    from granval.studies.accuracy import head_on_impact
    case = dict(k_n=1e4, N=50, integrator="verlet", tangential="static")
    rebound, spin = head_on_impact(case, e=0.97, friction=0.3, direction=direction)
    assert rebound == pytest.approx(0.97, rel=3e-3)
    assert spin < 1e-9  # no friction torque either


def test_rk2_history_does_not_read_stale_memory():
    """RK2 adds dt x rate to every spring, so every rate must be written (zero where there is no contact): the
    same impact, run after the heap was filled with junk of the arrays' sizes, gives the same bits."""
    from granval.studies.accuracy import head_on_impact
    case = dict(k_n=1e4, N=15, integrator="rk2", tangential="history")
    first = head_on_impact(case, direction=(1.0, 0.4, 0.0))
    for _ in range(50):
        junk = [np.full((k, 3), 1e3) for k in range(1, 9)]
        del junk
    again = head_on_impact(case, direction=(1.0, 0.4, 0.0))
    assert again == first
    assert first[0] == pytest.approx(0.97, rel=5e-3)
