"""Periodic boundaries, plane segments, fixed particles and the drag zone."""
import math

import numpy as np
import pytest

from scene_text import scene_toml

R = 0.0015
MASS = 2600.0 * 4.0 / 3.0 * math.pi * R ** 3


def test_periodic_wrap_around_keeps_the_motion_and_counts_images(run_numba):
    box = ((0, 0, 0), (0.02, 0.02, 0.02), (True, False, True))
    text = scene_toml(particles=[dict(position=(0.019, 0.01, 0.001), velocity=(1.0, 0, -0.5))], box=box,
                      tangential="none", friction=0.0, duration=0.05, output_interval=1e-3)
    traj = run_numba(text)
    assert traj.position[:, 0, 0].min() >= 0.0 and traj.position[:, 0, 0].max() < 0.02
    assert traj.image[-1, 0, 0] == 3 and traj.image[-1, 0, 2] == -2
    unwrapped = traj.unwrapped_position[:, 0]
    expected = np.array([0.019, 0.01, 0.001]) + np.outer(traj.time, [1.0, 0.0, -0.5])
    np.testing.assert_allclose(unwrapped, expected, atol=1e-12)


@pytest.mark.parametrize("tangential", ["static", "history"])
def test_a_collision_through_the_periodic_boundary_equals_one_inside_the_box(run_numba, tangential):
    """The same oblique, spinning pair, once across x = 0 and once in the middle of the box."""
    box = ((0, 0, 0), (0.02, 0.02, 0.02), (True, True, True))
    results = []
    for centre in (0.0, 0.01):
        a = ((centre - 1.01 * R) % 0.02, 0.01, 0.01)
        b = ((centre + 1.01 * R) % 0.02, 0.0105, 0.01)
        text = scene_toml(particles=[dict(position=a, velocity=(0.5, 0.1, 0), angular_velocity=(0, 0, 50)),
                                     dict(position=b, velocity=(-0.5, 0, 0.1), radius=0.8 * R)],
                          box=box, tangential=tangential, duration=1e-3, output_interval=1e-4)
        results.append(run_numba(text))
    through, inside = results
    assert np.abs(inside.velocity[-1] - inside.velocity[0]).max() > 0.1  # they did collide
    np.testing.assert_allclose(through.velocity, inside.velocity, atol=1e-9)
    np.testing.assert_allclose(through.angular_velocity, inside.angular_velocity, atol=1e-6)


def test_particles_cannot_pass_a_segment(run_numba):
    """Beads shot at a tilted parallelogram from both sides, at its face, edges and corners, all stay on their side."""
    rng = np.random.default_rng(7)
    corner, e1, e2 = np.array([0.0, 0.0, 0.0]), np.array([0.02, 0.005, 0.0]), np.array([0.0, 0.0, 0.015])
    normal = np.cross(e1, e2)
    normal /= np.linalg.norm(normal)
    particles = []
    for k in range(40):
        a, b = rng.uniform(-0.05, 1.05, 2)  # some aimed past the edges
        target = corner + a * e1 + b * e2
        side = 1.0 if k % 2 else -1.0
        start = target + side * normal * (R + 0.002) + rng.uniform(-1, 1, 3) * 0.0005
        particles.append(dict(position=start, velocity=-side * normal * rng.uniform(0.5, 3.0), radius=R * 0.5))
    text = scene_toml(particles=particles, segments=[(corner, e1, e2)], tangential="history", restitution=0.8,
                      duration=4e-3, output_interval=1e-4, skin=1.0)
    traj = run_numba(text)
    rel = traj.position - corner
    height = rel @ normal
    # in-plane coordinates (e1, e2 orthogonal here)
    s = rel @ e1 / (e1 @ e1)
    t = rel @ e2 / (e2 @ e2)
    over_face = (s > 0) & (s < 1) & (t > 0) & (t < 1)
    sign0 = np.sign(height[0])
    crossed = over_face & (np.sign(height) != sign0)
    assert not crossed.any()
    hit = over_face[0] & (np.abs(traj.velocity[-1] @ normal) > 0) & (np.sign(traj.velocity[-1] @ normal) == sign0)
    assert hit.sum() >= 20  # most were aimed at the face and came back
    assert (np.abs(height)[over_face] > 0.5 * 0.5 * R).all()  # never deeper than half a radius


def test_a_fixed_particle_is_an_infinite_mass(run_numba):
    """A bead bouncing head-on off a fixed bead rebounds as off a wall, and the fixed bead never moves."""
    e = 0.9
    text = scene_toml(particles=[dict(position=(0, 0, 0), fixed=True),
                                 dict(position=(2 * R + 1e-5, 0, 0), velocity=(-1.0, 0, 0))],
                      restitution=e, tangential="history", duration=2e-4, output_interval=2e-6)
    traj = run_numba(text)
    np.testing.assert_array_equal(traj.position[:, 0], 0.0)
    np.testing.assert_array_equal(traj.velocity[:, 0], 0.0)
    assert traj.velocity[-1, 1, 0] == pytest.approx(e, rel=5e-3)


def test_drag_zone_gives_the_terminal_velocity(run_numba):
    """Eq. 18 with c = m g / v_t^2: a bead falling through the zone settles at -v_t; outside it falls freely."""
    v_terminal, g = 0.3, 9.81
    text = scene_toml(particles=[dict(position=(0, 0.0, 0), velocity=(0, -1.0, 0)),
                                 dict(position=(0.01, 1.0, 0))],
                      drag=((-1, -10, -1), (0.005, 0.5, 1), v_terminal), gravity=(0, -g, 0), tangential="none",
                      friction=0.0, duration=0.2, output_interval=1e-3)
    traj = run_numba(text)
    assert traj.velocity[-1, 0, 1] == pytest.approx(-v_terminal, rel=1e-4)
    assert traj.velocity[-1, 1, 1] == pytest.approx(-g * traj.time[-1], rel=1e-9)


def test_wall_candidates_equal_the_exact_closest_point_test():
    """`geometry.wall_candidates` skips the closest-point search for a bead well off a segment's plane: the
    candidates must be exactly those of the full test (overlap > -skin) for beads all around a tilted segment,
    over its face, past its edges and corners, and in the band where the shortcut hands over to the search."""
    from granval.scene import parse_scene
    from granval.solver.engine import build_model
    from granval.solver.geometry import segment_contact, wall_candidates
    corner, e1, e2 = (-0.01, 0.0, -0.01), (0.02, 0.01, 0.0), (0.0, 0.0, 0.02)
    rng = np.random.default_rng(7)
    normal = np.cross(e1, e2) / np.linalg.norm(np.cross(e1, e2))
    s, t, off = rng.uniform(-0.3, 1.3, 1500), rng.uniform(-0.3, 1.3, 1500), rng.uniform(-0.008, 0.008, 1500)
    positions = (np.array(corner) + s[:, None] * np.array(e1) + t[:, None] * np.array(e2)
                 + off[:, None] * normal)
    particles = [dict(position=p, radius=0.001) for p in positions]
    model = build_model(parse_scene(scene_toml(particles=particles, segments=[(corner, e1, e2)])))
    for skin in (model.skin, 5 * model.skin):
        count, index = wall_candidates(positions, model.radius, model.fixed, model.planes, model.segments, skin)
        exact = np.array([segment_contact(*p, 0.001, model.segments[0])[0] > -skin for p in positions])
        assert count.tolist() == exact.astype(int).tolist()
        assert 50 < exact.sum() < 1400                      # both kinds of bead are there
        row = model.segments[0]
        ahead = np.abs((positions - row[:3]) @ row[9:12])
        band = (ahead > 0.001 + skin) & (ahead < 0.001 + 2 * skin)
        assert band.sum() > 5                               # beads in the hand-over band were tested
    walls = model.kernels.walls_for(positions, model.bodies, model.planes, model.segments, model.skin)
    assert walls.rows.tolist() == np.flatnonzero(walls.count).tolist()  # the wall loop's particles, in order


def test_near_image_is_the_minimum_image_within_one_and_a_half_lengths():
    """The pair loop's two selects (`geometry.near_image`) give `minimum_image`'s bits for |d| < 1.5 L (L = 0: no
    image), the edges at L/2 included; beyond, they do not, which is why the engine keeps coordinates near the box."""
    from granval.solver.geometry import minimum_image, near_image
    rng = np.random.default_rng(3)
    for length in (0.02, 0.517, 1.0, 0.0):
        scale = length if length > 0 else 1.0
        half = 0.5 * length
        d = np.concatenate([rng.uniform(-1.4999, 1.4999, 2000) * scale,
                            [0.0, -0.0, half, -half, np.nextafter(half, 1), np.nextafter(-half, -1),
                             np.nextafter(1.5 * length, 0), np.nextafter(-1.5 * length, 0), length, -length]])
        near = np.array([near_image(v, length) for v in d])
        exact = np.array([minimum_image(v, length) for v in d])
        assert near.tobytes() == exact.tobytes(), length
    assert near_image(1.6, 1.0) != minimum_image(1.6, 1.0)  # 0.6 against -0.4: the limit is real


def test_a_state_near_the_periodic_box_steps_as_inside_it_and_one_far_outside_is_refused():
    """A pair colliding across the periodic boundary steps to the same velocities when one bead is moved by hand
    one box length, to just outside the box (within `engine.NEAR_BOX`); moved two lengths, the state is refused
    by name and left as it was (the pair loop's minimum image holds only near the box: the test before)."""
    from granval.scene import parse_scene
    from granval.solver.engine import advance, build_model, copy_state, evaluate_forces, initial_state
    box = ((0, 0, 0), (0.02, 0.02, 0.02), (True, False, False))
    text = scene_toml(particles=[dict(position=(0.02 - 1.01 * R + 0.0004, 0.01, 0.01), velocity=(0.5, 0.1, 0),
                                      angular_velocity=(0, 0, 50)),
                                 dict(position=(1.01 * R + 0.0004, 0.0105, 0.01), velocity=(-0.5, 0, 0.1))],
                      box=box, tangential="history", duration=1e-3, output_interval=1e-4)
    model = build_model(parse_scene(text))
    inside = initial_state(model)
    while not np.abs(inside.force[:, 0]).min() > 1.0:  # until they touch, across the boundary
        advance(model, inside, 5)
        assert inside.step < 400
    outside = copy_state(inside)
    outside.x[1, 0] += 0.02   # just past the box's end, within a quarter length of it
    assert 0.02 < outside.x[1, 0] < 0.025
    force_inside, force_outside = np.zeros((2, 3)), np.zeros((2, 3))
    evaluate_forces(model, inside, force_inside, np.zeros((2, 3)))
    evaluate_forces(model, outside, force_outside, np.zeros((2, 3)))
    np.testing.assert_allclose(force_outside, force_inside, rtol=1e-9)
    advance(model, inside, 400)
    advance(model, outside, 400)
    assert np.abs(inside.v[0] - [0.5, 0.1, 0]).max() > 0.1  # they did collide
    np.testing.assert_allclose(outside.v, inside.v, atol=1e-9)
    np.testing.assert_allclose(outside.w, inside.w, atol=1e-6)
    far = copy_state(inside)
    far.x[1, 0] += 0.04
    moved = far.x.copy()
    with pytest.raises(ValueError, match=r"particle 1: position\[0\].*allowed \[-0.005, 0.025\) m"):
        advance(model, far, 10)
    assert far.x.tobytes() == moved.tobytes() and far.step == inside.step
