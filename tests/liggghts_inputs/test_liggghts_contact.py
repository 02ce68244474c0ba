"""Like-for-like: the Numba engine's "liggghts" variant against LIGGGHTS itself, frame by frame.

Every scene is tiny (one or two particles, a few hundred steps), so each test takes about a second.
"""

from functools import partial

import numpy as np
import pytest

import like_for_like
from scene_text import scene_toml


@pytest.fixture(autouse=True)
def liggghts_binary(liggghts):
    """Every test here needs LIGGGHTS (conftest: fails in CI when it is missing, skips elsewhere)."""
    return liggghts


run_both = partial(like_for_like.run_both, "liggghts")
# positions, velocities, spins to 1e-8 of their scale, and the kinetic energies of every frame to rtol 1e-8
assert_like_for_like = partial(like_for_like.assert_like_for_like, energy_rtol=1e-8)


def contact_text(variant, tangential, mu, k_t_ratio, e=0.9, damping_t=0.0):
    return f"""
[material]
density = 2500.0
restitution = {e}
friction = {mu}
[contact]
normal_stiffness = 1.0e4
tangential = "{tangential}"
tangential_stiffness = {k_t_ratio * 1.0e4}
tangential_damping = {damping_t}
variant = "{variant}"
[time]
steps_per_collision = 50
duration = 3.0e-4
output_interval = 1.0e-5
"""


def pair_scene(variant="liggghts", tangential="history", mu=0.5, k_t_ratio=2 / 7, **kw):
    """Two unequal, spinning particles meeting off-centre (the contact normal is not along the velocity)."""
    return contact_text(variant, tangential, mu, k_t_ratio, **kw) + """
[[particles]]
position = [0.0, 0.0, 0.0]
velocity = [0.3, 0.05, 0.0]
angular_velocity = [10.0, -30.0, 50.0]
radius = 0.002
[[particles]]
position = [0.0029525, 0.0013122, 0.0005577]
velocity = [-0.4, 0.0, 0.1]
angular_velocity = [0.0, 20.0, -40.0]
radius = 0.0012
"""


def plane_scene(variant="liggghts", tangential="history", mu=0.5, k_t_ratio=2 / 7, **kw):
    """A spinning sphere hitting the floor obliquely, under gravity."""
    return contact_text(variant, tangential, mu, k_t_ratio, **kw) + """
[gravity]
acceleration = [0.0, 0.0, -9.81]
[[walls.plane]]
point = [0.0, 0.0, 0.0]
normal = [0.0, 0.0, 1.0]
[[particles]]
position = [0.0, 0.0, 0.00205]
velocity = [0.3, -0.2, -0.5]
angular_velocity = [20.0, 40.0, -10.0]
radius = 0.002
"""


def friction_ratio(traj):
    """|tangential impulse| / |normal impulse| of the plane collision: = mu while sliding, < mu once it sticks."""
    dv = traj.velocity[-1, 0] - traj.velocity[0, 0]
    return float(np.hypot(dv[0], dv[1]) / abs(dv[2]))


SLIDING_MU, STICKING_MU = 0.05, 0.8


@pytest.mark.parametrize("k_t_ratio", [2 / 7, 1.0], ids=["kt=2/7kn", "kt=kn"])
@pytest.mark.parametrize("mu", [SLIDING_MU, STICKING_MU], ids=["slides", "sticks"])
@pytest.mark.parametrize("scene", [pair_scene, plane_scene], ids=["pair", "plane"])
def test_history_like_for_like(scene, mu, k_t_ratio, tmp_path):
    numba, liggghts = run_both(scene(mu=mu, k_t_ratio=k_t_ratio), tmp_path)
    assert np.abs(liggghts.angular_velocity[-1] - liggghts.angular_velocity[0]).max() > 1.0  # friction acted
    assert_like_for_like(numba, liggghts)
    if scene is plane_scene:  # the two friction values really are the two regimes
        ratio = friction_ratio(liggghts)
        if mu == SLIDING_MU:
            assert ratio == pytest.approx(mu, rel=0.05)
        else:
            assert ratio < 0.5 * mu


@pytest.mark.parametrize("mu", [SLIDING_MU, STICKING_MU], ids=["low-mu", "high-mu"])
@pytest.mark.parametrize("scene", [pair_scene, plane_scene], ids=["pair", "plane"])
def test_static_friction_like_for_like(scene, mu, tmp_path):
    numba, liggghts = run_both(scene(tangential="static", mu=mu), tmp_path)
    assert np.abs(liggghts.angular_velocity[-1] - liggghts.angular_velocity[0]).max() > 1.0
    assert_like_for_like(numba, liggghts)


@pytest.mark.parametrize("scene", [pair_scene, plane_scene], ids=["pair", "plane"])
def test_tangential_dashpot_like_for_like(scene, tmp_path):
    numba, liggghts = run_both(scene(damping_t=1e-3, mu=0.5), tmp_path)
    assert_like_for_like(numba, liggghts)


def test_no_friction_like_for_like(tmp_path):
    numba, liggghts = run_both(pair_scene(tangential="none", mu=0.5), tmp_path)
    assert_like_for_like(numba, liggghts)
    # without friction nothing changes a spin
    np.testing.assert_array_equal(liggghts.angular_velocity[-1], liggghts.angular_velocity[0])


SEGMENT = """
[material]
density = 2500.0
restitution = 0.9
friction = 0.3
[contact]
normal_stiffness = 1.0e4
tangential = "history"
variant = "liggghts"
[time]
duration = 3.0e-4
output_interval = 1.0e-5
[gravity]
acceleration = [0.0, -9.81, 0.0]
[[walls.segment]]
corner = [-0.01, 0.0, -0.01]
edge1 = [0.02, 0.005, 0.0]
edge2 = [0.0, 0.0, 0.02]
[[particles]]
position = {position}
velocity = [0.2, -0.5, 0.1]
angular_velocity = [20.0, 40.0, -10.0]
radius = 0.002
"""


@pytest.mark.parametrize("where", ["face", "edge"])
def test_tilted_segment_like_for_like(where, tmp_path):
    """A tilted STL segment, hit on its face and just beyond its edge (LIGGGHTS' mesh edge contact)."""
    corner, e1, e2 = np.array([-0.01, 0.0, -0.01]), np.array([0.02, 0.005, 0.0]), np.array([0.0, 0.0, 0.02])
    normal = np.cross(e2, e1) / np.linalg.norm(np.cross(e2, e1))
    if where == "face":
        position = corner + 0.4 * e1 + 0.3 * e2 + 0.00205 * normal
    else:
        position = corner + e1 + 0.5 * e2 + 0.0016 * normal + 0.0012 * e1 / np.linalg.norm(e1)
    numba, liggghts = run_both(SEGMENT.format(position=[float(c) for c in position]), tmp_path)
    assert np.abs(liggghts.velocity[-1, 0, 1] - liggghts.velocity[0, 0, 1]) > 0.5  # it bounced
    assert_like_for_like(numba, liggghts)


# --- a contact that parts and touches again ---------------------------------------------------------

REBOUND = """
[material]
density = 2500.0
restitution = 0.5
friction = {mu}
[contact]
normal_stiffness = 1.0e4
tangential = "history"
variant = "liggghts"
[time]
steps_per_collision = 50
duration = {duration}
output_interval = 1.0e-4
[gravity]
acceleration = [0.0, 0.0, -9.81]
[[particles]]
position = [0.0, 0.0, 0.0]
radius = 0.002
fixed = true
[[particles]]
position = {position}
velocity = {velocity}
angular_velocity = [5.0, -3.0, 2.0]
radius = 0.002
"""


def touches(traj):
    """Per frame, whether the free bead touches the frozen one."""
    return np.linalg.norm(traj.position[:, 1] - traj.position[:, 0], axis=1) < 0.004


@pytest.mark.parametrize("mu", [0.1, 0.8])
def test_a_pair_that_parts_and_touches_before_the_rebuild_keeps_its_spring(mu, tmp_path):
    """A spinning bead bounces on a frozen one and lands again 14 ms later, 0.25 mm up and down, less than half
    the skin: LIGGGHTS keeps the first contact's spring for the second (the variant too, to round-off), where
    a spring zeroed at parting gives 0.3-0.8 rad/s more spin within three frames of the landing."""
    text = REBOUND.format(mu=mu, duration=1.6e-2, position=[0.0004, 0.0001, 0.00397], velocity=[0.02, -0.01, -0.05])
    numba, liggghts = run_both(text, tmp_path)
    parts = np.flatnonzero(np.diff(touches(liggghts).astype(int)))
    assert len(parts) >= 3                       # it touched, parted and touched again
    assert_like_for_like(numba, liggghts)
    # the same state just before the second landing, started afresh (no spring): the landing differs
    k = int(parts[1]) - 5
    restart = REBOUND.format(mu=mu, duration=1.0e-3, position=[float(c) for c in liggghts.position[k, 1]],
                             velocity=[float(c) for c in liggghts.velocity[k, 1]])
    restart = restart.replace("[5.0, -3.0, 2.0]", str([float(c) for c in liggghts.angular_velocity[k, 1]]))
    fresh = tmp_path / "fresh"
    fresh.mkdir()
    _, afresh = run_both(restart, fresh)
    n = len(afresh.time)
    assert np.abs(afresh.angular_velocity[:, 1] - liggghts.angular_velocity[k:k + n, 1]).max() > 0.1


def test_a_pair_that_parts_beyond_the_skin_starts_afresh(tmp_path):
    """Bounced 6.8 mm up, beyond the skin, the list is rebuilt in flight: the spring is gone at the landing."""
    text = REBOUND.format(mu=0.1, duration=9.0e-2, position=[0.00002, 0.0, 0.00397], velocity=[0.0, 0.0, -0.5])
    numba, liggghts = run_both(text, tmp_path)
    assert len(np.flatnonzero(np.diff(touches(liggghts).astype(int)))) >= 3
    assert_like_for_like(numba, liggghts)


def heap_text(mu):
    """36 soft beads stacked a few um apart on a floor, periodic in x and z: contacts part and touch again every few
    steps and the list is rebuilt as they fall, the channels' dense flow in small."""
    rng = np.random.default_rng(3)
    r = 0.0015
    parts = [dict(position=(-0.0045 + 0.00305 * i + 2e-5 * rng.uniform(), r + 0.00305 * j + 1e-5,
                            0.0015 + 0.00305 * k + 2e-5 * rng.uniform()),
                  velocity=tuple(float(c) for c in rng.uniform(-0.05, 0.05, 3)), radius=r * (1 + 0.01 * rng.uniform()))
             for i in range(4) for j in range(3) for k in range(3)]
    return scene_toml(particles=parts, planes=[((0, 0, 0), (0, 1, 0))],
                      box=((-0.006, -0.01, 0.0), (0.006, 0.03, 0.009), (True, False, True)), gravity=(0.0, -9.81, 0.0),
                      friction=mu, restitution=0.5, normal_stiffness=2.0e3, variant="liggghts", tangential="history",
                      steps_per_collision=20, duration=0.02, output_interval=5e-4)


@pytest.mark.parametrize("mu", [0.092, 0.5])
def test_a_settling_heap_like_for_like(mu, tmp_path):
    """Through the heap's partings, re-touches and rebuilds the variant stays with LIGGGHTS to round-off for 20 ms
    (chaos then amplifies the round-off: 1e-8 is passed after 30-70 ms). A spring zeroed at parting, or a rebuild a
    step off, leaves LIGGGHTS at the first re-touch (tests above; docs/liggghts.md)."""
    numba, liggghts = run_both(heap_text(mu), tmp_path)
    box = liggghts.box_hi - liggghts.box_lo
    touching = []
    for x in liggghts.position[::2]:
        d = x[:, None, :] - x[None, :, :]
        d[..., [0, 2]] -= box[[0, 2]] * np.round(d[..., [0, 2]] / box[[0, 2]])
        r = liggghts.radius[:, None] + liggghts.radius[None, :]
        touching.append(np.triu(np.linalg.norm(d, axis=2) < r, 1))
    touching = np.array(touching)
    assert touching[-1].sum() >= 8                                    # a heap: its beads lean on each other
    assert (touching[:-1] & ~touching[1:]).sum() >= 5                 # and contacts parted on the way
    assert_like_for_like(numba, liggghts)


# --- head-on restitution against every kind of partner -----------------------------------------------

HEAD_ON = """
[material]
density = 2600.0
restitution = 0.97
friction = 0.0
[contact]
normal_stiffness = 1.0e5
variant = "{variant}"
[time]
steps_per_collision = 50
duration = 2.0e-4
output_interval = 2.0e-6
[[particles]]
position = [0.0, 0.0, 0.00151]
velocity = [0.0, 0.0, -1.0]
radius = 0.0015
"""

PARTNERS = {
    "sphere": """
[[particles]]
position = [0.0, 0.0, -0.00151]
velocity = [0.0, 0.0, 1.0]
radius = 0.0015
""",
    "plane": """
[[walls.plane]]
point = [0.0, 0.0, 0.0]
normal = [0.0, 0.0, 1.0]
""",
    # hit at (a, b) = (0.3, 0.6), away from the diagonal that splits the STL into two triangles
    "segment": """
[[walls.segment]]
corner = [-0.003, -0.006, 0.0]
edge1 = [0.01, 0.0, 0.0]
edge2 = [0.0, 0.01, 0.0]
""",
    "frozen": """
[[particles]]
position = [0.0, 0.0, -0.00151]
radius = 0.0015
fixed = true
""",
}


MEASURED_E = {"sphere": 0.970933925187079, "plane": 0.9704237276170316, "segment": 0.9704237276170316,
              "frozen": 0.9704237276170187}


def restitution(traj):
    """e = -(normal rebound velocity) / (normal approach velocity) of particle 0 relative to its partner."""
    v = traj.velocity[:, 0, 2] - (traj.velocity[:, 1, 2] if traj.velocity.shape[1] > 1 else 0.0)
    return float(-v[-1] / v[0])


@pytest.mark.parametrize("partner", list(PARTNERS))
def test_head_on_restitution(partner, tmp_path):
    numba, liggghts = run_both(HEAD_ON.format(variant="liggghts") + PARTNERS[partner], tmp_path)
    e_numba, e_liggghts = restitution(numba), restitution(liggghts)
    assert abs(e_numba - e_liggghts) <= 1e-6, (e_numba, e_liggghts)
    # pinned LIGGGHTS values (target e = 0.97; dt = tau/60 here): a plane, a mesh and a frozen particle all
    # give the same e because LIGGGHTS uses the mobile mass as m_eff against each of them
    assert e_liggghts == pytest.approx(MEASURED_E[partner], abs=1e-9)
    assert_like_for_like(numba, liggghts)


# --- the paper's laws against LIGGGHTS: measured differences, pinned ------------------------------------
# The numbers were measured with LIGGGHTS 3.8.0 and the solver of 45cfe26; a change of either law
# (or of the deck) moves them out of their +-20 % bands: update them deliberately. Where they come from:
#  - head-on: the paper's dashpot sees a predicted full-step velocity, LIGGGHTS' the Verlet half-step one;
#  - oblique pair: unequal radii, so Eq. 10's per-pair eta_n differs from LIGGGHTS' m_eff * gamman of the mean
#    particle (about 2 % in the rebound); plus lever arms R vs R - d/2 and the spring's rotation vs projection;
#  - oblique plane: one particle (gamman exact), so only the lever arms, the spring and the velocity seen differ.
BAND = 0.2

PAPER_HEAD_ON = {"sphere": 2.79e-5, "plane": 6.91e-6, "segment": 6.91e-6, "frozen": 6.91e-6}


@pytest.mark.parametrize("partner", list(PARTNERS))
def test_paper_head_on_restitution_band(partner, tmp_path):
    numba, liggghts = run_both(HEAD_ON.format(variant="paper") + PARTNERS[partner], tmp_path)
    assert "paper" in liggghts.attrs["model_differences"]
    diff = abs(restitution(numba) - restitution(liggghts))
    measured = PAPER_HEAD_ON[partner]
    assert (1 - BAND) * measured <= diff <= (1 + BAND) * measured, (
        f"paper-vs-LIGGGHTS restitution difference {diff:.4g} left its band around {measured:.4g}: if a law was "
        "changed on purpose, re-measure and update PAPER_HEAD_ON")


def rebound_difference(numba, liggghts):
    """|v_numba - v_liggghts| / |v_liggghts| of the final velocities, the worst particle."""
    a, b = numba.velocity[-1], liggghts.velocity[-1]
    return float((np.linalg.norm(a - b, axis=1) / np.linalg.norm(b, axis=1)).max())


PAPER_OBLIQUE = {("pair", "history", SLIDING_MU): 0.02193, ("pair", "history", STICKING_MU): 0.02457,
                 ("pair", "static", SLIDING_MU): 0.02193, ("pair", "static", STICKING_MU): 0.02258,
                 ("plane", "history", SLIDING_MU): 0.001715, ("plane", "history", STICKING_MU): 0.003391,
                 ("plane", "static", SLIDING_MU): 0.001715, ("plane", "static", STICKING_MU): 0.001968}


@pytest.mark.parametrize("key", list(PAPER_OBLIQUE), ids=lambda k: "-".join(map(str, k)))
def test_paper_oblique_rebound_band(key, tmp_path):
    partner, tangential, mu = key
    scene = pair_scene if partner == "pair" else plane_scene
    numba, liggghts = run_both(scene(variant="paper", tangential=tangential, mu=mu), tmp_path)
    diff = rebound_difference(numba, liggghts)
    measured = PAPER_OBLIQUE[key]
    assert (1 - BAND) * measured <= diff <= (1 + BAND) * measured, (
        f"paper-vs-LIGGGHTS rebound difference {diff:.4g} left its band around {measured:.4g}: if a law was "
        "changed on purpose, re-measure and update PAPER_OBLIQUE")
