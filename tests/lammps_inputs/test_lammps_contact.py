"""Like-for-like: the Numba engine's "lammps" variant against LAMMPS itself (gran/hooke, gran/hooke/history and
their wall fixes), frame by frame: head-on, oblique with spin (sticking and sliding), static friction, wall
impacts on an axis-aligned plane, the same plane across a periodic axis (a plane region), a tilted plane and a
plate. Every scene is tiny (one or two particles, a few hundred steps); all share gravity and a floor so that the
Numba kernels compile for few switch sets (the periodic axis adds one).

One wall law is not the one LAMMPS documents: its `fix wall/gran hooke/history` (22 Jul 2025, update 4) scales the
tangential spring by the contact radius sqrt(d R) (the Hertz/Mindlin path), and `fix wall/gran/region` with a
plane region does the same. `test_wall_history_spring_fault` holds that exact law (written out step by step here)
for both fixes and that the two engines differ by it.
"""
import math
from functools import partial

import numpy as np
import pytest

import like_for_like
from granval.lammps_inputs.render import render_scene
from granval.lammps_inputs.runner import find_lmp
from granval.physics import lammps_gammas, particle_masses, time_step
from granval.scene import parse_scene
from like_for_like import assert_like_for_like, relative_difference


@pytest.fixture(autouse=True)
def lmp():
    """LAMMPS is installed by the project (pyproject's dependencies): a missing `lmp` fails, loudly."""
    return find_lmp()


run_both = partial(like_for_like.run_both, "lammps")


def contact_text(tangential, mu, damping_t=0.0, e=0.8):
    return f"""
[material]
density = 2600.0
restitution = {e}
friction = {mu}
[contact]
normal_stiffness = 2.0e4
tangential = "{tangential}"
tangential_stiffness = 8.0e3
tangential_damping = {damping_t}
variant = "lammps"
[time]
steps_per_collision = 40
duration = 2.5e-4
output_interval = 1.0e-5
[gravity]
acceleration = [0.0, 0.0, -9.81]
"""


FAR_FLOOR = """
[[walls.plane]]
point = [0.0, 0.0, -0.05]
normal = [0.0, 0.0, 1.0]
"""


def head_on(tangential="history", mu=0.4, **kw):
    """Two unequal beads meeting centre to centre along x (no tangential motion: the normal law alone)."""
    return contact_text(tangential, mu, **kw) + FAR_FLOOR + """
[[particles]]
position = [0.0, 0.0, 0.0]
velocity = [0.5, 0.0, 0.0]
radius = 0.0015
[[particles]]
position = [0.00261, 0.0, 0.0]
velocity = [-0.3, 0.0, 0.0]
radius = 0.0011
"""


def oblique(tangential="history", mu=0.4, **kw):
    """Two unequal spinning beads meeting off-centre in 3-D."""
    return contact_text(tangential, mu, **kw) + FAR_FLOOR + """
[[particles]]
position = [0.0, 0.0, 0.0]
velocity = [0.25, -0.1, 0.05]
angular_velocity = [-40.0, 15.0, 60.0]
radius = 0.0018
[[particles]]
position = [0.002836, -0.00131, 0.000898]
velocity = [-0.35, 0.1, -0.05]
angular_velocity = [25.0, 0.0, -35.0]
radius = 0.0014
"""


def on_floor(tangential="static", mu=0.3, **kw):
    """A spinning bead striking the floor z = 0 obliquely (fix wall/gran zplane)."""
    return contact_text(tangential, mu, **kw) + """
[[walls.plane]]
point = [0.0, 0.0, 0.0]
normal = [0.0, 0.0, 1.0]
[[particles]]
position = [0.0, 0.0, 0.00153]
velocity = [0.4, 0.15, -0.6]
angular_velocity = [30.0, -20.0, 10.0]
radius = 0.0015
"""


PERIODIC_Z = """
[box]
lo = [-0.01, -0.01, -0.01]
hi = [0.01, 0.01, 0.02]
periodic = [false, false, true]
"""


def on_periodic_floor(tangential="static", mu=0.3, **kw):
    """The floor z = 0 lying across the periodic z axis (a closed bed's floor): fix wall/gran refuses a wall in a
    periodic dimension, so the deck has it as a plane region with fix wall/gran/region."""
    return on_floor(tangential, mu, **kw).replace("[[walls.plane]]", PERIODIC_Z + "[[walls.plane]]", 1)


def on_tilted(tangential="static", mu=0.3, **kw):
    """A bead striking a plane tilted 30 degrees about y (fix wall/gran/region, region plane), floor far below."""
    c, s = math.cos(math.radians(30.0)), math.sin(math.radians(30.0))
    return contact_text(tangential, mu, **kw) + FAR_FLOOR + f"""
[[walls.plane]]
point = [0.0, 0.0, 0.0]
normal = [{-s!r}, 0.0, {c!r}]
[[particles]]
position = [{-s * 0.00153!r}, 0.0, {c * 0.00153!r}]
velocity = [0.2, 0.3, -0.5]
angular_velocity = [0.0, 25.0, 0.0]
radius = 0.0015
"""


def on_plate(tangential="static", mu=0.3, **kw):
    """A bead striking the middle of a plate (segment: a thin prism region), floor far below."""
    return contact_text(tangential, mu, **kw) + FAR_FLOOR + """
[[walls.segment]]
corner = [-0.01, -0.01, 0.0]
edge1 = [0.02, 0.0, 0.0]
edge2 = [0.0, 0.02, 0.0]
[[particles]]
position = [0.0, 0.0, 0.00153]
velocity = [-0.3, 0.2, -0.5]
angular_velocity = [10.0, 10.0, -30.0]
radius = 0.0015
"""


def test_head_on(tmp_path):
    numba, lammps = run_both(head_on(), tmp_path)
    v0, v1 = lammps.velocity[0], lammps.velocity[-1]
    approach = v0[0, 0] - v0[1, 0]
    rebound = v1[1, 0] - v1[0, 0]
    assert 0.7 < rebound / approach < 0.9              # they met and parted (e = 0.8 for the mean pair)
    assert_like_for_like(numba, lammps)


@pytest.mark.parametrize("mu", [0.05, 0.9], ids=["slides", "sticks"])
def test_oblique_with_spin(mu, tmp_path):
    numba, lammps = run_both(oblique(mu=mu, damping_t=2e-4), tmp_path)
    assert np.abs(lammps.angular_velocity[-1] - lammps.angular_velocity[0]).max() > 1.0   # friction acted
    assert_like_for_like(numba, lammps)


@pytest.mark.parametrize("scene", [oblique, on_floor, on_periodic_floor, on_tilted, on_plate],
                         ids=["pair", "floor", "periodic-floor", "tilted-plane", "plate"])
def test_sliding_static_friction(scene, tmp_path):
    numba, lammps = run_both(scene(tangential="static", mu=0.3), tmp_path)
    assert np.abs(lammps.angular_velocity[-1] - lammps.angular_velocity[0]).max() > 1.0
    assert_like_for_like(numba, lammps)


def test_wall_impact_head_on_with_history(tmp_path):
    """Straight down onto the floor: the spring stays empty, and the wall's normal law equals the variant's."""
    text = on_floor(tangential="history").replace("velocity = [0.4, 0.15, -0.6]", "velocity = [0.0, 0.0, -0.6]")
    text = text.replace("angular_velocity = [30.0, -20.0, 10.0]", "angular_velocity = [0.0, 0.0, 0.0]")
    numba, lammps = run_both(text, tmp_path)
    assert lammps.velocity[-1, 0, 2] > 0.4                # it bounced
    assert_like_for_like(numba, lammps)


def radius_scaled_wall_history(scene):
    """The frames of one bead on the floor z = 0 under the law LAMMPS' fix wall/gran hooke/history runs: velocity
    Verlet (fix nve/sphere), F_n = k_n d - m gamman v_n, the spring s += v_t dt then projected, F_t = -k_t a s -
    m gammat v_t with a = sqrt(d R), spring + dashpot capped at mu |F_n| and s reset to -(F_t + m gammat v_t) /
    (k_t a). (The variant, and LAMMPS' own pair style, have a = 1.)"""
    ts = time_step(scene)
    dt = ts.dt
    gamman, gammat = (g[1] for g in lammps_gammas(scene))
    m = float(particle_masses(scene)[0])
    r = float(scene.particles.radius[0])
    inertia = 0.4 * m * r * r
    k_n, k_t, mu = scene.contact.normal_stiffness, scene.contact.tangential_stiffness, scene.material.friction
    n = np.array([0.0, 0.0, 1.0])

    def forces(x, v, w, s, advance):
        f, torque = m * scene.gravity, np.zeros(3)
        d = r - x[2]
        if d <= 0.0:
            return f, torque, np.zeros(3)
        vn = v @ n
        vt = v - vn * n - np.cross(r * w, n)
        fn = k_n * d - m * gamman * vn
        s = s + vt * dt if advance else s.copy()
        grown = np.linalg.norm(s)
        s = s - (s @ n) * n
        a = math.sqrt(d * r)
        ft = -k_t * a * s - m * gammat * vt
        cap = mu * abs(fn)
        if np.linalg.norm(ft) > cap:
            if grown != 0.0:
                ft = ft * cap / np.linalg.norm(ft)
                s = -(ft + m * gammat * vt) / (k_t * a)
            else:
                ft = np.zeros(3)
        return f + fn * n + ft, -r * np.cross(n, ft), s

    x = scene.particles.position[0].copy()
    v = scene.particles.velocity[0].copy()
    w = scene.particles.angular_velocity[0].copy()
    s = np.zeros(3)
    f, torque, _ = forces(x, v, w, s, False)
    frames = [(x, v, w)]
    for step in range(1, ts.total_steps + 1):
        v = v + 0.5 * dt * f / m
        w = w + 0.5 * dt * torque / inertia
        x = x + dt * v
        f, torque, s = forces(x, v, w, s, True)
        v = v + 0.5 * dt * f / m
        w = w + 0.5 * dt * torque / inertia
        if step % ts.steps_per_frame == 0:
            frames.append((x, v, w))
    return [np.array(q)[:, None, :] for q in zip(*frames)]


def test_a_plane_across_a_periodic_axis_is_a_plane_region(tmp_path):
    """Only the plane across the periodic axis leaves fix wall/gran: the others keep their Xplane walls."""
    text = on_periodic_floor().replace("[[walls.plane]]", "[[walls.plane]]\npoint = [-0.01, 0.0, 0.0]\n"
                                       "normal = [1.0, 0.0, 0.0]\n[[walls.plane]]", 1)
    render_scene(parse_scene(text), tmp_path)
    walls = [line for line in (tmp_path / "walls.in").read_text().splitlines() if line and line[0] != "#"]
    assert walls == ["fix plane_1 free wall/gran ${pair_style_wall} ${k_n} ${k_t} ${gamman_wall} ${gammat_pw} ${mu} 1 "
                     "xplane -0.01 NULL",
                     "region plane_2 plane 0.0 0.0 0.0 0.0 0.0 1.0 side in units box",
                     "fix plane_2 free wall/gran/region ${pair_style_wall} ${k_n} ${k_t} ${gamman_wall} ${gammat_pw} "
                     "${mu} 1 region plane_2"]


@pytest.mark.parametrize("tangential", ["static", "history"])
def test_an_elastic_wall(tangential, tmp_path):
    """Restitution 1: gamman = 0, which LAMMPS' wall fixes divide gammat by (NaN forces); the deck gives the walls
    WALL_GAMMAN_FLOOR instead, and LAMMPS equals the variant (gamman = 0) per frame. Straight down for history
    (its wall spring is the radius-scaled one: test_wall_history_spring_fault)."""
    text = on_floor(tangential=tangential, e=1.0)
    if tangential == "history":
        text = text.replace("velocity = [0.4, 0.15, -0.6]", "velocity = [0.0, 0.0, -0.6]")
        text = text.replace("angular_velocity = [30.0, -20.0, 10.0]", "angular_velocity = [0.0, 0.0, 0.0]")
    params = render_scene(parse_scene(text), tmp_path / "deck").folder / "params.in"
    assert "variable gamman_wall index 1e-200" in params.read_text().splitlines()
    numba, lammps = run_both(text, tmp_path)
    assert abs(lammps.velocity[-1, 0, 2] - 0.6) < 5e-3      # it bounced elastically (e = 0.8: 0.48)
    assert_like_for_like(numba, lammps)


@pytest.mark.parametrize("scene", [on_floor, on_periodic_floor], ids=["wall-gran", "wall-gran-region"])
def test_wall_history_spring_fault(scene, tmp_path):
    """LAMMPS' history walls (fix wall/gran hooke/history, and fix wall/gran/region with a plane region: the same
    fault) run the radius-scaled spring above, to 1e-8 per frame, and so differ from the classic law (the variant)
    by far more than the like-for-like tolerance."""
    text = scene(tangential="history", mu=0.3)
    numba, lammps = run_both(text, tmp_path)
    x, v, w = radius_scaled_wall_history(parse_scene(text))
    for name, ref in (("position", x), ("velocity", v), ("angular_velocity", w)):
        y = getattr(lammps, name)
        diff = float(np.abs(ref - y).max() / np.abs(y).max())
        assert diff <= 1e-8, f"{name}: LAMMPS against the radius-scaled spring {diff:.3e}"
    assert relative_difference(numba, lammps, "angular_velocity") > 1e-2

