"""Verlet's overlap test reads only the entries that can touch (`kernels.nearer`, `neighbours.near_entries`): an
entry whose gap, when the list was built, exceeded twice the largest displacement since then cannot touch, so
leaving it out changes nothing: the forces, torques, energy terms and springs are the very bits of testing every
entry. A spring that holds something is read whatever its gap, so a contact that ends is still released."""
import numpy as np
import pytest

from granval.solver.data import Springs
from granval.solver.engine import advance, copy_state, rebuild
from granval.solver.neighbours import list_gaps, max_displacement_squared, near_entries
from test_solver_mirror import loaded


def evaluate(m, s, contacts):
    """One evaluation with springs advancing by dt and the steps' marks: what it writes."""
    n, (_, _, shear) = len(s.x), s.nbr
    out = shear.copy()
    force, torque, energy = np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 3))
    springs = Springs(shear, out, np.zeros((0, 3)), s.wall_shear, s.wall_shear.copy(), np.zeros((0, 0, 3)),
                      m.kernels.held_springs(shear))
    m.kernels.compute_forces(s.x, s.v, s.w, s.v, s.w, m.bodies, contacts, m.walls(s.x), springs, m.law, m.field,
                             m.timestep.dt, force, torque, energy)
    return dict(force=force, torque=torque, energy=energy, springs=out)


def settled_list(tangential="history", steps=6):
    """The mirror tests' loaded cloud, its list built anew and `steps` steps taken since (none rebuilds it)."""
    m, s = loaded("paper", "verlet", True, tangential)
    rebuild(m, s)
    rebuilds = s.rebuilds
    advance(m, s, steps)
    assert s.rebuilds == rebuilds
    return m, s


def near_contacts(m, s, worst, room=None):
    """The steps' contacts for particles that moved at most sqrt(worst) since the list was built, with `room`
    (the steps' least unless given)."""
    start, index, shear = s.nbr
    gap = list_gaps(s.x_built, m.radius, m.box_len, start, index)
    every = m.kernels.contacts_for(start, index, m.bodies.fixed, gap)
    return every, gap, m.kernels.nearer(every, gap, m.kernels.held_springs(shear), np.sqrt(worst),
                                        m.kernels.NEAR_ROOM * m.skin if room is None else room)


@pytest.mark.parametrize("tangential", ["history", "static"])
def test_the_near_entries_give_the_bits_of_every_entry(tangential):
    m, s = settled_list(tangential)
    worst = max_displacement_squared(s.x, s.x_built, m.fixed, m.box_len)
    assert worst > 0.0                                   # the beads moved since the list was built
    every, gap, near = near_contacts(m, s, worst)
    assert near.near_start[-1] < 0.9 * every.tested_start[-1]  # the test reads fewer entries
    tested = every.tested[:every.tested_start[-1]]
    assert (gap[tested] < 0).sum() < near.near_start[-1]  # ... than it has, but more than touched at the build
    full, filtered = evaluate(m, s, every), evaluate(m, s, near)
    for name in full:
        assert full[name].tobytes() == filtered[name].tobytes(), name


def test_a_contact_that_formed_since_the_build_is_read_and_a_blind_choice_misses_it():
    """A bead pushed onto the partner nearest to it that it did not touch when the list was built: the entries
    chosen for the displacements there read the new contact, bit for bit as testing every entry does;
    chosen as if nothing had moved (and without room to move), they miss it, so the check can fail."""
    m, s = settled_list()
    start, index, _ = s.nbr
    every, gap, _ = near_contacts(m, s, 0.0)
    owner = np.repeat(np.arange(len(start) - 1), np.diff(start))
    tested = every.tested[:every.tested_start[-1]]
    apart = tested[gap[tested] > 0]                          # gaps are per list entry
    k = apart[np.argmin(gap[apart])]
    i, j = owner[k], index[k]
    d = s.x[j] - s.x[i]
    d -= m.box_len * np.round(d / m.box_len)
    r = np.linalg.norm(d)
    s.x[i] += (r - m.radius[i] - m.radius[j] + 2e-6) * d / r  # 2 um into its partner
    worst = max_displacement_squared(s.x, s.x_built, m.fixed, m.box_len)
    _, _, near = near_contacts(m, s, worst)
    _, _, blind = near_contacts(m, s, 0.0, room=0.0)
    full, seen, missed = evaluate(m, s, every), evaluate(m, s, near), evaluate(m, s, blind)
    for name in full:
        assert full[name].tobytes() == seen[name].tobytes(), name
    assert not np.array_equal(full["force"][i], missed["force"][i])


def test_a_loaded_spring_is_read_whatever_its_gap():
    tested_start, tested = np.array([0, 2, 3]), np.array([0, 2, 3])
    gap = np.array([1e-3, 1.0, 1e-6, 1e-3, 1.0])                # per list entry; 1 and 4 are not tested
    held = np.zeros(5, np.uint8)
    held[3] = 1                                           # entry 3's spring holds something
    near_start, near = near_entries(tested_start, tested, gap, held, 1e-4)
    assert near_start.tolist() == [0, 1, 2] and near[:2].tolist() == [2, 3]
    near_start, near = near_entries(tested_start, tested, gap, np.zeros(0, np.uint8), 1e-4)
    assert near_start.tolist() == [0, 1, 1] and near[:1].tolist() == [2]  # without marks: the gaps alone


def test_steps_through_rebuilds_choose_their_entries_again():
    """Long enough for the displacements to outgrow the first choice and for the list to be rebuilt: the state
    is that of the same steps taken one call at a time (each call chooses afresh from its own start)."""
    m, s = loaded("paper", "verlet", True)
    one = copy_state(s)
    advance(m, s, 120)
    for _ in range(120):
        advance(m, one, 1)
    assert s.rebuilds > 0
    for a, b in zip((s.x, s.v, s.w, *s.nbr), (one.x, one.v, one.w, *one.nbr)):
        assert a.tobytes() == b.tobytes()
