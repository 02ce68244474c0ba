"""Invariants: energy at e = 1 (Verlet symplectic, RK2 gains), momentum, angular momentum, cell list = brute force."""
import math

import numpy as np
import pytest

from granval.physics import collision_time
from granval.scene import parse_scene
from granval.solver.engine import build_model, initial_state
from granval.solver.data import Springs
from granval.solver.neighbours import list_gaps
from clusters import cluster
from scene_text import scene_toml

R = 0.0015
MASS = 2600.0 * 4.0 / 3.0 * math.pi * R ** 3


def rattle(integrator, n, bounces=300):
    """A frictionless bead bouncing between two planes 0.2 mm further apart than its diameter, at 1 m/s."""
    gap = 2e-4
    tau = collision_time(1.0, MASS, 1e5)
    period = 2 * (gap / 1.0 + tau)
    return scene_toml(particles=[dict(position=(0, R + gap / 2, 0), velocity=(0, 1.0, 0))],
                      planes=[((0, 0, 0), (0, 1, 0)), ((0, 2 * R + gap, 0), (0, -1, 0))], restitution=1.0,
                      friction=0.0, tangential="none", integrator=integrator, steps_per_collision=n,
                      duration=period * bounces / 2, output_interval=period * bounces / 20)


def test_verlet_keeps_energy_over_hundreds_of_bounces(run_numba):
    traj = run_numba(rattle("verlet", 50))
    drift = traj.kinetic_energy[-1] / traj.kinetic_energy[0] - 1
    assert abs(drift) < 1e-3


@pytest.mark.parametrize("n,low,high", [(50, 0.03, 0.15), (20, 1.0, 2.5)])
def test_rk2_gains_energy_as_documented(run_numba, n, low, high):
    """|G|^2 = 1 + (w dt)^4 / 4 per step: about +7 % after 300 bounces at N = 50, +171 % at N = 20."""
    traj = run_numba(rattle("rk2", n))
    gain = traj.kinetic_energy[-1] / traj.kinetic_energy[0] - 1
    assert low < gain < high


@pytest.mark.parametrize("tangential", ["none", "static", "history"])
@pytest.mark.parametrize("variant", ["paper", "liggghts"])
def test_momentum_is_conserved_to_round_off(run_numba, variant, tangential):
    traj = run_numba(cluster(variant, tangential))
    momentum = np.einsum("fnk,n->fk", traj.velocity, traj.mass)
    scale = np.abs(traj.velocity[0]).max() * traj.mass.sum()
    np.testing.assert_allclose(momentum - momentum[0], 0.0, atol=1e-12 * scale)


@pytest.mark.parametrize("tangential", ["static", "history"])
def test_liggghts_lever_arms_conserve_angular_momentum(run_numba, tangential):
    """With lever arms R - d/2 the two arms add up to the centre distance, so L = sum r x m v + I w is exact."""
    traj = run_numba(cluster("liggghts", tangential))
    inertia = 0.4 * traj.mass * traj.radius ** 2
    orbital = np.einsum("n,fnk->fk", traj.mass, np.cross(traj.position, traj.velocity))
    spin = np.einsum("n,fnk->fk", inertia, traj.angular_velocity)
    total = orbital + spin
    scale = (np.linalg.norm(traj.position[0], axis=1) * np.linalg.norm(traj.velocity[0], axis=1) * traj.mass
             + np.linalg.norm(traj.angular_velocity[0], axis=1) * inertia).sum()
    assert np.abs(spin[-1] - spin[0]).max() > 1e-3 * scale  # contacts did exchange spin
    np.testing.assert_allclose(total - total[0], 0.0, atol=1e-11 * scale)


@pytest.mark.parametrize("periodic", [False, True])
def test_cell_list_forces_equal_brute_force(periodic):
    side = 6 * 2.1 * R  # the lattice continues across the faces: contacts through the boundary
    box = ((0, 0, 0), (side, side, side), (True, True, True)) if periodic else None
    scene = parse_scene(cluster("paper", "history", n=216, box=box, spacing=2.1))
    model = build_model(scene)
    state = initial_state(model)
    n = scene.particles.count
    assert state.nbr[1].size < n * (n - 1) / 4  # the cell list really prunes (a full list: n(n-1) at most)
    brute_start = (np.arange(n + 1) * (n - 1)).astype(np.int64)
    brute_index = np.array([j for i in range(n) for j in range(n) if j != i], np.int64)  # every pair, both sides
    force, torque = np.zeros((n, 3)), np.zeros((n, 3))
    m = model
    springs = Springs(np.zeros((len(brute_index), 3)), np.zeros((len(brute_index), 3)), np.zeros((0, 3)),
                      state.wall_shear, state.wall_shear.copy(), np.zeros((0, 0, 3)), np.zeros(0, np.uint8))
    gap = list_gaps(state.x, m.radius, m.box_len, brute_start, brute_index)
    contacts = m.kernels.contacts_for(brute_start, brute_index, m.bodies.fixed, gap)
    m.kernels.compute_forces(state.x, state.v, state.w, state.v, state.w, m.bodies, contacts, m.walls(state.x),
                             springs, m.law, m.field, 0.0, force, torque, np.zeros((n, 3)))
    in_contact = np.abs(force).sum(axis=1) > 0
    assert in_contact.sum() > n / 4
    np.testing.assert_allclose(state.force, force, rtol=0, atol=1e-12 * np.abs(force).max())
    np.testing.assert_allclose(state.torque, torque, rtol=0, atol=1e-12 * np.abs(torque).max())


THREADS_SCRIPT = """
import hashlib, sys
import numpy as np
sys.path.insert(0, sys.argv[1])
from clusters import cluster
from granval.scene import parse_scene
from granval.solver.engine import advance, build_model, initial_state
model = build_model(parse_scene(cluster("paper", "history", n=1331, spacing=2.1)))
state = initial_state(model)
advance(model, state, 300)
h = hashlib.sha256()
for a in (state.x, state.v, state.w, state.nbr[2]):
    h.update(np.ascontiguousarray(a).tobytes())
print(h.hexdigest())
"""


def test_one_and_two_threads_give_the_same_bits():
    """Each pair once, each particle's sum by one thread in list order: no thread count changes a bit
    (1331 beads: the threaded kernels; fresh processes, since make exports NUMBA_NUM_THREADS=1)."""
    import os
    import subprocess
    import sys
    from pathlib import Path
    digests = []
    for threads in ("1", "2"):
        env = dict(os.environ, NUMBA_NUM_THREADS=threads)
        out = subprocess.run([sys.executable, "-c", THREADS_SCRIPT, str(Path(__file__).parents[1])], env=env,
                             capture_output=True, text=True, check=True)
        digests.append(out.stdout.strip().splitlines()[-1])
    assert digests[0] == digests[1]
