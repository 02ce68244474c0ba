"""Objectivity: a sticking pair rotated rigidly keeps its spring, which turns with the pair, and feels no spurious
tangential force (docs/verification-benchmarks.md, section 3): exactly so with LIGGGHTS' lever arms R - d/2; the
paper's lever arms R (Eq. 13) see the rigid rotation slide at d Omega, and that is the only drift. The pair is moved by hand (positions, velocities and
spins of a rigid rotation) and the force kernel advances its spring each step, as in a run."""
import math

import numpy as np
import pytest

from granval.scene import parse_scene
from granval.solver.data import Springs
from granval.solver.engine import build_model, contacts_of, initial_state
from scene_text import scene_toml

R, D = 0.0015, 2e-6  # radius, overlap (0.13 % of R)
OMEGA = 40.0         # rad/s about z, perpendicular to the normal: the tangent plane turns


def rotation(theta):
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@pytest.mark.parametrize("variant", ["paper", "liggghts"])
def test_rigidly_rotated_sticking_pair(variant):
    x0 = np.array([[0.0, R - D / 2, 0.0], [0.0, -R + D / 2, 0.0]])
    text = scene_toml(particles=[dict(position=p, radius=R) for p in x0], friction=10.0, restitution=0.9,
                      variant=variant, normal_stiffness=1e5)
    m = build_model(parse_scene(text))
    s = initial_state(m)
    start, index, shear = s.nbr
    assert list(np.diff(start)) == [1, 1]  # the full list: the pair on both sides, entry k on particle k
    spring0 = np.array([3e-7, 0.0, 2e-7])  # in the tangent plane (n = +-y), loaded, below the cap
    shear[0], shear[1] = spring0, -spring0  # the two copies of one spring (kernels.pair_contact)
    dt = m.timestep.dt
    steps = int(round(0.5 * math.pi / OMEGA / dt))  # a quarter turn
    omega = np.array([0.0, 0.0, OMEGA])
    tangential = []
    for k in range(steps + 1):
        q = rotation(OMEGA * k * dt)
        s.x[:] = x0 @ q.T
        s.v[:] = np.cross(omega, s.x)
        s.w[:] = omega
        springs = Springs(shear, shear, np.zeros((0, 3)), s.wall_shear, s.wall_shear, np.zeros((0, 0, 3)),
                          np.zeros(0, np.uint8))
        contacts = contacts_of(m, s)
        m.kernels.compute_forces(s.x, s.v, s.w, s.v, s.w, m.bodies, contacts,
                                 m.walls(s.x), springs, m.law, m.field, dt if k else 0.0, s.force, s.torque,
                                 np.zeros((2, 3)))
        n = (s.x[0] - s.x[1]) / np.linalg.norm(s.x[0] - s.x[1])
        f = s.force[0]
        tangential.append((q, f - (f @ n) * n, np.array(shear[0])))
    q0, f0, _ = tangential[0]
    theta = OMEGA * dt * steps
    assert theta == pytest.approx(0.5 * math.pi, rel=1e-3)
    qe, fe, spring_end = tangential[-1]
    if variant == "liggghts":
        # lever arms R - d/2: a rigid rotation has exactly no sliding velocity; the spring's direction follows the
        # pair at every step, and its projection shortens it by cos(Omega dt) per step (O(dt), 4e-5 here)
        for q, ft, spring in tangential[1:]:
            expected = q @ f0
            # (the projection shortens only the spring's part in the plane of rotation: its direction may turn by
            # as much as its length shrinks, no more)
            shrink = 1.0 - math.cos(OMEGA * dt) ** steps
            assert np.linalg.norm(np.cross(ft, expected)) <= shrink * np.linalg.norm(f0) ** 2
            assert np.linalg.norm(ft) >= np.linalg.norm(f0) * math.cos(OMEGA * dt) ** steps * (1 - 1e-12)
        assert np.linalg.norm(spring_end) == pytest.approx(np.linalg.norm(spring0), rel=1e-4)
    else:
        # the stored spring is rotated with its length kept, but the paper's lever arms R (Eq. 13) put the contact
        # point of R w at d/2 beyond the overlap's middle: a rigid rotation slides there at d Omega. Over the turn
        # the spring gains exactly that slip, d theta along the turning tangent, and nothing else
        drift = spring_end - qe @ spring0
        assert np.linalg.norm(drift) == pytest.approx(D * theta, rel=0.01)
        along = np.cross(omega, qe @ np.array([0.0, 1.0, 0.0]))  # the rotation's tangent at the contact
        assert np.linalg.norm(np.cross(drift, along)) < 0.01 * np.linalg.norm(drift) * np.linalg.norm(along)
    # the spring really turned with the pair: a quarter turn about z takes its part in the x-y plane to a right angle
    assert abs(fe[:2] @ f0[:2]) < 0.05 * np.linalg.norm(f0[:2]) * np.linalg.norm(fe[:2])
