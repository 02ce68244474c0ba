"""`Springs.pair_held`: the one-byte marks that let the overlap test skip reading every entry's spring (Verlet's
steps keep them, `kernels.advance`). With or without the marks the kernel must release exactly the same springs:
one that still held something when its contact ended (its energy booked as lost, the spring zeroed), and not one
whose spring was zero although its entry touched (a head-on contact never loads its spring)."""
import numpy as np

from granval.scene import parse_scene
from granval.solver.data import Springs
from granval.solver.engine import build_model, contacts_of, initial_state
from scene_text import scene_toml

R = 0.0015


def pair(gap):
    """Two beads along y, `gap` apart (negative: overlapping), with the history law; (model, state)."""
    x0 = np.array([[0.0, R + gap / 2, 0.0], [0.0, -R - gap / 2, 0.0]])
    text = scene_toml(particles=[dict(position=p, radius=R) for p in x0], friction=0.5, restitution=0.9,
                      normal_stiffness=1e5, tangential="history")
    m = build_model(parse_scene(text))
    return m, initial_state(m)


def evaluate(m, s, shear, held):
    """One force evaluation at the state's positions with the springs `shear` (in place) and the marks `held`."""
    force, torque, energy = np.zeros((2, 3)), np.zeros((2, 3)), np.zeros((2, 3))
    springs = Springs(shear, shear, np.zeros((0, 3)), s.wall_shear, s.wall_shear, np.zeros((0, 0, 3)), held)
    contacts = contacts_of(m, s)
    m.kernels.compute_forces(s.x, s.v, s.w, s.v, s.w, m.bodies, contacts, m.walls(s.x), springs, m.law, m.field,
                             m.timestep.dt, force, torque, energy)
    return force, energy


def test_marks_are_the_springs_that_hold_something():
    m, s = pair(-2e-6)
    shear = np.array([[1e-7, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, -0.0, 3e-9]])
    assert m.kernels.held_springs(shear).tolist() == [1, 0, 1]  # -0.0 is zero, as the kernel's test has it


def test_an_ended_contact_is_released_alike_with_and_without_marks():
    m, s = pair(+1e-6)  # apart: the contact has just ended, its two spring copies still loaded
    loaded = np.array([[2e-7, 0.0, 1e-7], [-2e-7, 0.0, -1e-7]])
    plain, marked = loaded.copy(), loaded.copy()
    held = m.kernels.held_springs(marked)
    f_plain, e_plain = evaluate(m, s, plain, np.zeros(0, np.uint8))
    f_marked, e_marked = evaluate(m, s, marked, held)
    assert (e_plain[:, 2] > 0).all()                      # the energy the spring held, booked as lost
    assert np.array_equal(e_marked, e_plain) and np.array_equal(f_marked, f_plain)
    assert not plain.any() and not marked.any()           # both springs zeroed
    # the marks now say: not touching (the pair is tested at its first bead's entry, `kernels.contacts_for`)
    assert held[0] == 0


def test_a_touching_entry_with_a_zero_spring_releases_nothing():
    m, s = pair(-2e-6)
    shear = np.zeros((2, 3))
    held = m.kernels.held_springs(shear)
    evaluate(m, s, shear, held)                           # touching: marked, but a head-on pair loads no spring
    assert held[0] == 1 and not shear.any()               # (the pair's tested entry, as above)
    s.x[0, 1] += 4e-6                                     # now apart
    _, energy = evaluate(m, s, shear, held)
    assert held[0] == 0
    assert np.array_equal(energy[:, 2], np.zeros(2))      # nothing held, nothing lost
