"""Hard cases stay stable: each test asserts the physics (closed forms of docs/verification.md), not
just that nothing raised. Plus the guards: the dt stability limit, runaway energy, deep overlaps, fast impacts.

K = m R^2 / I = 5/2 for a solid sphere; w_n = sqrt(k_n / m*); Verlet is stable for w dt < 2.
"""
import math

import h5py
import numpy as np
import pytest

from granval import cli
from granval.scene import SceneError, parse_scene
from granval.solver import engine
from granval.solver.engine import SimulationError, build_model, initial_state, run_scene
from granval.solver.guards import ContactWarning, check_initial_overlaps, initial_overlaps
from granval.solver.neighbours import build_neighbours
from granval.physics import collision_time, time_step
from granval.trajectory import read_trajectory
from scene_text import scene_toml

R = 0.0015
DENSITY = 2600.0
MASS = DENSITY * 4.0 / 3.0 * math.pi * R ** 3
K_N = 1.0e5
G = 9.81


def mass_of(r):
    return DENSITY * 4.0 / 3.0 * math.pi * r ** 3


# --- e = 1: no energy drift with Verlet ---------------------------------------------------------------------

def gas(integrator, n_side=5, seed=2):
    """n_side^3 frictionless beads, e = 1, random velocities of about 1 m/s in a fully periodic box (solid
    fraction 6 %): about 60 collisions per bead over the run."""
    rng = np.random.default_rng(seed)
    spacing = 4.0 * R
    side = n_side * spacing
    cells = [(a, b, c) for a in range(n_side) for b in range(n_side) for c in range(n_side)]
    particles = [dict(position=(np.array(c) + 0.5) * spacing, velocity=rng.normal(0, 1.0, 3),
                      radius=R * rng.uniform(0.9, 1.1)) for c in cells]
    return scene_toml(particles=particles, box=((0, 0, 0), (side, side, side), (True, True, True)),
                      restitution=1.0, friction=0.0, tangential="none", integrator=integrator,
                      duration=0.03, output_interval=1e-3)


def elastic_energy(traj, frame, k_n=K_N):
    """0.5 k_n d^2 summed over the overlapping pairs of one frame (periodic minimum image)."""
    x, r = traj.position[frame], traj.radius
    d = x[:, None, :] - x[None, :, :]
    length = traj.box_hi - traj.box_lo
    d -= length * np.rint(d / length)
    overlap = r[:, None] + r[None, :] - np.linalg.norm(d, axis=2)
    np.fill_diagonal(overlap, 0.0)
    return 0.25 * k_n * np.sum(np.clip(overlap, 0.0, None) ** 2)  # each pair twice: 0.5 * 0.5


def test_elastic_gas_keeps_its_energy_with_verlet_and_rk2_drifts(run_numba):
    """Verlet is symplectic: total (kinetic + elastic) energy errs by O(dt^2) per collision at the contact's
    onset and end, no exponential drift. Measured over about 3700 collisions at N = 50: Verlet +1.4e-4 (4e-8 per
    collision), RK2 +4.4e-4 (it gains (1 + (w dt)^4 / 4) per contact step)."""
    drifts = {}
    for integrator in ("verlet", "rk2"):
        traj = run_numba(gas(integrator))
        total = traj.kinetic_energy + np.array([elastic_energy(traj, f) for f in range(len(traj.time))])
        drifts[integrator] = total / total[0] - 1.0
        momentum = np.einsum("fnk,n->fk", traj.velocity, traj.mass)
        scale = np.abs(traj.velocity[0]).max() * traj.mass.sum()
        np.testing.assert_allclose(momentum - momentum[0], 0.0, atol=1e-12 * scale)
    assert np.abs(drifts["verlet"]).max() < 3e-4
    assert drifts["rk2"][-1] > 2 * np.abs(drifts["verlet"]).max()  # the test does tell them apart


def bed(integrator="verlet"):
    """Three layers of frictionless e = 1 beads bouncing on a floor under gravity, periodic in x and z."""
    rng = np.random.default_rng(5)
    side = 4
    length = side * 2.5 * R
    particles = [dict(position=((a + 0.5) * 2.5 * R, (2.0 + 3.0 * c) * R, (b + 0.5) * 2.5 * R),
                      velocity=rng.normal(0, 0.3, 3), radius=R)
                 for a in range(side) for b in range(side) for c in range(3)]
    return scene_toml(particles=particles, planes=[((0, 0, 0), (0, 1, 0))],
                      box=((0, 0, 0), (length, 1.0, length), (True, False, True)), gravity=(0, -G, 0),
                      restitution=1.0, friction=0.0, tangential="none", integrator=integrator, duration=0.1,
                      output_interval=2e-3)


def test_elastic_bouncing_bed_keeps_kinetic_plus_potential_energy(run_numba):
    """E = KE + sum m g y + elastic energy (pairs and floor) over 0.1 s of a bouncing bed: measured Verlet
    max |drift| 4.5e-5, RK2 +4.1e-4."""
    drifts = {}
    for integrator in ("verlet", "rk2"):
        traj = run_numba(bed(integrator))
        potential = G * traj.position[:, :, 1] @ traj.mass
        floor = 0.5 * K_N * np.sum(np.clip(R - traj.position[:, :, 1], 0.0, None) ** 2, axis=1)
        pairs = np.array([elastic_energy(traj, f) for f in range(len(traj.time))])
        total = traj.kinetic_energy + potential + floor + pairs
        drifts[integrator] = total / total[0] - 1.0
        assert np.abs(traj.velocity[-1] - traj.velocity[0]).max() > 0.1  # the bed did bounce
    assert np.abs(drifts["verlet"]).max() < 1e-4
    assert drifts["rk2"][-1] > 3 * np.abs(drifts["verlet"]).max()


# --- size ratio -------------------------------------------------------------------------------------------

@pytest.mark.parametrize("ratio", [3, 5, 10])
@pytest.mark.parametrize("e", [0.6, 0.95])
def test_size_ratio_keeps_restitution_and_momentum(run_numba, ratio, e):
    """A small bead hits a bead `ratio` times larger head-on: separation / approach = e, momentum conserved, and
    dt comes from the pair's own m* (the small bead's mass, nearly)."""
    big, small = R, R / ratio
    m_big, m_small = mass_of(big), mass_of(small)
    reduced = m_big * m_small / (m_big + m_small)
    tau = collision_time(e, reduced, K_N)
    v_small, v_big = -1.0, 1.0 * m_small / m_big  # zero total momentum
    gap = 0.5 * (v_big - v_small) * tau / 50
    text = scene_toml(particles=[dict(position=(0, 0, 0), velocity=(v_big, 0, 0), radius=big),
                                 dict(position=(big + small + gap, 0, 0), velocity=(v_small, 0, 0), radius=small)],
                      restitution=e, friction=0.3, tangential="history", duration=1.5 * tau,
                      output_interval=tau / 50)
    traj = run_numba(text)
    separation = traj.velocity[-1, 1, 0] - traj.velocity[-1, 0, 0]
    assert separation / (v_big - v_small) == pytest.approx(e, rel=2e-3)
    momentum = traj.velocity[:, :, 0] @ traj.mass
    np.testing.assert_allclose(momentum, 0.0, atol=1e-14 * m_small)
    assert traj.attrs["collision_time"] == pytest.approx(tau, rel=1e-12)


# --- grazing impacts --------------------------------------------------------------------------------------

def plane_impact(v_t, v_n, *, e=0.9, mu=0.0, tangential="none", k_n=K_N, n=50, speed_gap=True):
    tau = collision_time(e, MASS, k_n)
    gap = 0.5 * v_n * tau / n if speed_gap else 0.0
    return scene_toml(particles=[dict(position=(0, R + gap, 0), velocity=(v_t, -v_n, 0))],
                      planes=[((0, 0, 0), (0, 1, 0))], restitution=e, friction=mu, tangential=tangential,
                      normal_stiffness=k_n, steps_per_collision=n, duration=1.6 * tau, output_interval=tau / n)


@pytest.mark.parametrize("angle", [89.0, 89.9, 89.99])
def test_grazing_impact_on_a_plane_gets_no_normal_kick(run_numba, angle):
    """At 89.99 deg from the normal V_n = 1.7e-4 |V|: the rebound is still e V_n, the tangential velocity is
    untouched by a frictionless wall, energy is not gained."""
    speed = 1.0
    v_n, v_t = speed * math.cos(math.radians(angle)), speed * math.sin(math.radians(angle))
    traj = run_numba(plane_impact(v_t, v_n))
    vx, vy, _ = traj.velocity[-1, 0]
    assert vy / v_n == pytest.approx(0.9, rel=2e-3)
    assert vx == v_t
    assert traj.kinetic_energy[-1] <= traj.kinetic_energy[0]


@pytest.mark.parametrize("angle", [89.0, 89.9])
def test_grazing_impact_with_friction_slides_as_coulomb_says(run_numba, angle):
    """Gross sliding (|V_t| >> mu (1+e)(1+K) V_n): v_x' = v_x - mu (1+e) V_n, w' R = -(5/2) mu (1+e) V_n."""
    mu, e = 0.3, 0.9
    v_n, v_t = math.cos(math.radians(angle)), math.sin(math.radians(angle))
    traj = run_numba(plane_impact(v_t, v_n, e=e, mu=mu, tangential="history"))
    vx, vy, _ = traj.velocity[-1, 0]
    wz = traj.angular_velocity[-1, 0, 2]
    impulse = mu * (1 + vy / v_n) * v_n
    assert v_t - vx == pytest.approx(impulse, rel=0.02)
    assert -wz * R == pytest.approx(2.5 * impulse, rel=0.02)
    assert traj.kinetic_energy[-1] < traj.kinetic_energy[0]


def test_grazing_pair_keeps_energy_and_a_near_miss_does_nothing(run_numba):
    """Two e = 1 frictionless beads passing with impact parameter b = (1 - 1e-4)(R1 + R2) (overlap 2e-4 R at most):
    energy and momentum kept, a deflection happens; at b = (1 + 1e-4)(R1 + R2) nothing at all changes."""
    results = []
    for b in (1 - 1e-4, 1 + 1e-4):
        text = scene_toml(particles=[dict(position=(-0.004, 0, 0), velocity=(1.0, 0, 0)),
                                     dict(position=(0.004, 2 * R * b, 0), velocity=(-1.0, 0, 0))],
                          restitution=1.0, friction=0.0, tangential="none", duration=8e-3, output_interval=1e-4)
        results.append(run_numba(text))
    hit, miss = results
    assert abs(hit.velocity[-1, 0, 1]) > 1e-4  # deflected
    assert hit.kinetic_energy[-1] == pytest.approx(hit.kinetic_energy[0], rel=1e-9)
    np.testing.assert_allclose(hit.mass @ hit.velocity[-1], 0.0, atol=1e-15 * MASS)
    assert np.array_equal(miss.velocity[-1], miss.velocity[0])


# --- static friction at v_t -> 0: a sphere on an incline ---------------------------------------------------

def incline(theta_deg, tangential, mu=0.3, duration=0.05, n=50):
    """A bead resting on the plane y = 0 with gravity tilted by theta: g = G (sin, -cos, 0). It starts at its
    equilibrium overlap m g cos(theta) / k_n, so no normal oscillation hides the tangential motion."""
    theta = math.radians(theta_deg)
    sink = MASS * G * math.cos(theta) / K_N
    return scene_toml(particles=[dict(position=(0, R - sink, 0))], planes=[((0, 0, 0), (0, 1, 0))],
                      gravity=(G * math.sin(theta), -G * math.cos(theta), 0), restitution=0.5, friction=mu,
                      tangential=tangential, steps_per_collision=n, duration=duration, output_interval=1e-3)


def fitted_acceleration(traj):
    return np.polyfit(traj.time, traj.velocity[:, 0, 0], 1)[0]


@pytest.mark.parametrize("tangential", ["history", "static"])
@pytest.mark.parametrize("theta", [10.0, 30.0])
def test_below_the_rolling_limit_the_contact_sticks_and_the_sphere_rolls(run_numba, tangential, theta):
    """A sphere has no rolling resistance, so on any slope it moves; what friction holds still is the contact point.
    Below tan(theta) = (1 + K) mu = 3.5 mu (46 deg at mu = 0.3; the friction angle atan(mu) = 16.7 deg lies in
    between) it rolls without slip: a = g sin(theta) / (1 + 1/K) = (5/7) g sin(theta), v_contact = v - w R ~ 0.
    The static model (Eq. 16) chatters at v_t -> 0, bounded by one step's drive and friction kick; the history
    spring oscillates elastically about sticking."""
    traj = run_numba(incline(theta, tangential))
    a = fitted_acceleration(traj)
    sin, cos = math.sin(math.radians(theta)), math.cos(math.radians(theta))
    assert a == pytest.approx(5 / 7 * G * sin, rel=5e-3)
    slip = traj.velocity[:, 0, 0] + R * traj.angular_velocity[:, 0, 2]
    if tangential == "history":
        # the spring starts relaxed: an undamped sticking oscillation of velocity amplitude g sin / w_t
        w_t = math.sqrt(3.5 * (2 / 7) * K_N / MASS)
        bound = G * sin / w_t
    else:
        # each step the slip moves by the drive g sin dt and flips under the friction kick 3.5 mu g cos dt
        bound = (3.5 * 0.3 * G * cos + G * sin) * traj.attrs["dt"]
    assert np.abs(slip).max() < 1.1 * bound
    assert np.abs(slip).max() < 1e-3 * traj.velocity[-1, 0, 0]  # "no slip": tiny next to the rolling speed
    assert abs(traj.position[-1, 0, 1] - traj.position[0, 0, 1]) < 1e-3 * R  # stays on the plane


@pytest.mark.parametrize("tangential", ["history", "static"])
def test_above_the_limit_it_slides_with_coulomb_acceleration(run_numba, tangential):
    """theta = 60 deg > atan(3.5 mu): gross sliding, a = g (sin - mu cos), spin-up mu g cos / (R / K)."""
    theta = math.radians(60.0)
    traj = run_numba(incline(60.0, tangential))
    assert fitted_acceleration(traj) == pytest.approx(G * (math.sin(theta) - 0.3 * math.cos(theta)), rel=5e-3)
    alpha = np.polyfit(traj.time, traj.angular_velocity[:, 0, 2], 1)[0]
    assert -alpha * R == pytest.approx(2.5 * 0.3 * G * math.cos(theta), rel=5e-3)


# --- stiff contacts with the automatic dt -----------------------------------------------------------------

@pytest.mark.parametrize("e", [0.5, 0.9])
def test_stiff_contact_with_the_automatic_dt_keeps_restitution(run_numba, e):
    """k_n = 2.1e6 N/m (tau = 1.3e-5 s for a 1.5 mm glass bead on a wall): dt = tau/50 follows, e stays exact."""
    k_n = 2.1e6
    traj = run_numba(plane_impact(0.0, 1.0, e=e, k_n=k_n))
    assert traj.attrs["dt"] <= collision_time(e, MASS, k_n) / 50
    assert traj.velocity[-1, 0, 1] == pytest.approx(e, rel=2e-3)


# --- the dt guard -----------------------------------------------------------------------------------------

def rattle(integrator="verlet", dt=None, steps_per_collision=50, bounces=40, tangential="none", e=1.0, **kw):
    """A bead bouncing between two planes 0.2 mm further apart than its diameter, e = 1, at 1 m/s."""
    gap = 2e-4
    tau = collision_time(1.0, MASS, K_N)
    period = 2 * (gap + tau)
    text = scene_toml(particles=[dict(position=(0, R + gap / 2, 0), velocity=(0, 1.0, 0.2))],
                      planes=[((0, 0, 0), (0, 1, 0)), ((0, 2 * R + gap, 0), (0, -1, 0))], restitution=e,
                      friction=0.3 if tangential != "none" else 0.0, tangential=tangential, integrator=integrator,
                      steps_per_collision=steps_per_collision, duration=period * bounces / 2,
                      output_interval=period / 2, **kw)
    if dt is not None:
        text = text.replace("[gravity]", f"dt = {dt!r}\n[gravity]")
    return text


def verlet_limit_undamped(m_star=MASS, k_n=K_N):
    """Half (the safety factor) of the single-contact bound 2 / w_n."""
    return 0.5 * 2.0 / math.sqrt(k_n / m_star)


def test_explicit_dt_below_the_limit_is_used_and_above_it_is_refused():
    limit = verlet_limit_undamped()  # e = 1: no damping, dt <= 0.5 x 2 / w_n exactly
    ts = time_step(parse_scene(rattle(dt=0.5 * limit)))
    assert ts.stability_limit == pytest.approx(limit, rel=1e-12)
    assert ts.dt <= 0.5 * limit and ts.dt > 0.45 * limit  # lowered only to divide the output interval
    with pytest.raises(SceneError) as err:
        time_step(parse_scene(rattle(dt=1.01 * limit)))
    message = str(err.value)
    assert "[time] dt" in message and f"{1.01 * limit:g}" in message and f"{limit:.4g}" in message
    assert "velocity Verlet" in message


def test_the_limit_is_the_real_one(tmp_path, monkeypatch):
    """Just below the limit an e = 0.97 rattle never gains energy over 200 bounces; at 0.9 of the bare
    single-contact bound 2 / w_n (1.8 x the limit; guard bypassed) it runs away within a few bounces and the energy
    guard stops it, naming the step and the particle. Measured (max KE / KE_0 over 200 bounces): e = 0.97 stays
    at 1 up to 0.5 of 2 / w_n and gains from 0.55 on. At e = 1 nothing damps the random-phase error of each contact:
    the energy random-walks at any dt (1.04 at 0.15, 1.28 at 0.25, 5.2 at 0.45): an accuracy limit, not stability."""
    limit = time_step(parse_scene(rattle(e=0.97))).stability_limit
    below = parse_scene(rattle(dt=0.97 * limit, bounces=200, e=0.97))
    run_scene(below, tmp_path / "below.h5", progress=False)
    ke = read_trajectory(tmp_path / "below.h5").kinetic_energy
    assert ke.max() <= ke[0] * (1 + 1e-9)
    assert ke[-1] > 0.01 * ke[0]  # and it did not stop

    real_time_step = engine.time_step

    def too_coarse(scene):
        ts = real_time_step(scene)
        steps = max(1, round(ts.steps_per_frame * 0.97 / 1.8))
        return type(ts)(dt=ts.dt * ts.steps_per_frame / steps, collision_time=ts.collision_time,
                        steps_per_frame=steps, frames=ts.frames, total_steps=steps * ts.frames,
                        stability_limit=limit)
    monkeypatch.setattr(engine, "time_step", too_coarse)
    with pytest.raises(SimulationError) as err:
        run_scene(below, tmp_path / "above.h5", progress=False)
    message = str(err.value)
    assert "runaway kinetic energy" in message and "particle ids [0]" in message and "at step" in message


@pytest.mark.parametrize("integrator,words", [("verlet", "sticking tangential"), ("rk2", "RK2")])
def test_the_limit_knows_the_tangential_mode_and_rk2(integrator, words):
    """History with k_t = k_n: w_t = sqrt(3.5) w_n sets the limit (0.5 x 1.07 sqrt(m*/k_n), docs/verification.md); RK2's
    bound is its own (one undamped contact may gain 5 %: w dt <= 0.396)."""
    text = rattle(integrator=integrator, tangential="history", tangential_stiffness=K_N)
    ts = time_step(parse_scene(text))
    if integrator == "verlet":
        assert ts.stability_limit == pytest.approx(0.5 * 2 / math.sqrt(3.5) * math.sqrt(MASS / K_N), rel=1e-12)
    else:
        assert ts.stability_limit == pytest.approx(0.3965 / math.sqrt(3.5 * K_N / MASS), rel=1e-3)
    with pytest.raises(SceneError, match=words):
        time_step(parse_scene(rattle(integrator=integrator, tangential="history", tangential_stiffness=K_N,
                                     dt=1.01 * ts.stability_limit)))


def test_an_automatic_dt_made_unstable_by_a_stiff_tangential_spring_is_refused():
    text = rattle(tangential="history", tangential_stiffness=20 * K_N, steps_per_collision=4)
    with pytest.raises(SceneError, match=r"steps_per_collision = 4 .* tangential_stiffness"):
        time_step(parse_scene(text))


# --- the run-time guard -----------------------------------------------------------------------------------

def test_runaway_energy_stops_the_run_keeps_the_frames_and_spares_an_earlier_run(tmp_path, capsys):
    """RK2 at N = 4 with e = 1 gains about 40 % per bounce: the guard stops it at 10 x the energy budget."""
    out = tmp_path / "run.h5"
    good = tmp_path / "good.toml"
    good.write_text(rattle(bounces=4))
    assert cli.main(["run", str(good), "--out", str(out), "--quiet"]) == 0
    before = out.read_bytes()
    bad = tmp_path / "bad.toml"
    bad.write_text(rattle(integrator="rk2", steps_per_collision=4, bounces=200))
    assert cli.main(["run", str(bad), "--out", str(out), "--quiet"]) == 3
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert "became unstable at step" in err and "particle ids [0]" in err and "run.failed.h5" in err
    assert "last good frame is frame" in err
    assert out.read_bytes() == before  # the earlier good run is untouched
    with h5py.File(tmp_path / "run.failed.h5", "r") as f:
        assert not f.attrs.get("complete", False) and "unstable" in f.attrs["failed"]
        frames = len(f["particles/all/position/step"])
        last = int(err.split("last good frame is frame ")[1].split()[0])
        assert frames == last + 1 > 1
    with pytest.raises(ValueError, match="incomplete"):
        read_trajectory(tmp_path / "run.failed.h5")
    assert not (tmp_path / "run.h5.checkpoint").exists() and not (tmp_path / "run.h5.frames").exists()


def test_non_finite_state_is_caught_at_its_step(tmp_path, monkeypatch):
    """A NaN appearing at step 123 (injected: the kernels do not make one here) is pinned to that step by replaying
    the frame one step at a time, and to the particle that has it."""
    real_advance = engine.advance

    def poisoned(model, state, n_steps):
        for _ in range(n_steps):
            real_advance(model, state, 1)
            if state.step == 123:
                state.v[1, 2] = np.nan
    monkeypatch.setattr(engine, "advance", poisoned)
    text = scene_toml(particles=[dict(position=(0, 0.01, 0)), dict(position=(0.01, 0.01, 0))], friction=0.0,
                      tangential="none", duration=1e-3, output_interval=1e-4)
    with pytest.raises(SimulationError) as err:
        run_scene(parse_scene(text), tmp_path / "r.h5", progress=False)
    assert "at step 123 " in str(err.value) and "non-finite" in str(err.value) and "ids [1]" in str(err.value)


# --- deep initial overlaps --------------------------------------------------------------------------------

def pair(overlap_fraction, *, wall=False):
    d = overlap_fraction * R
    particles = [dict(position=(0, 0.01, 0)), dict(position=(2 * R - d, 0.01, 0))]
    planes = []
    if wall:
        particles = [dict(position=(0, R - d, 0))]
        planes = [((0, 0, 0), (0, 1, 0))]
    return scene_toml(particles=particles, planes=planes, restitution=0.9, friction=0.0, tangential="none",
                      duration=1e-3, output_interval=1e-4)


@pytest.mark.parametrize("wall", [False, True])
def test_deep_initial_overlaps_are_refused_naming_the_particles(wall):
    """More than 10 % of the smaller radius: a bad packing, refused before a step is taken."""
    with pytest.raises(SceneError) as err:
        check_initial_overlaps(parse_scene(pair(0.3, wall=wall), "pack.toml"))
    message = str(err.value)
    assert message.startswith("pack.toml: ") and "[[particles]] #1" in message and "30.0 %" in message
    assert ("[[walls.plane]] #1" if wall else "particle id 1") in message
    check_initial_overlaps(parse_scene(pair(0.05, wall=wall)))  # a mild overlap is allowed


def test_deep_overlap_through_the_cli_and_a_mild_one_is_released_within_its_energy(tmp_path, capsys):
    path = tmp_path / "pack.toml"
    path.write_text(pair(0.3))
    assert cli.main(["run", str(path), "--out", str(tmp_path / "r.h5"), "--quiet"]) == 2
    assert "initial overlap" in capsys.readouterr().err and not (tmp_path / "r.h5").exists()
    scene = parse_scene(pair(0.05))
    [(i, partner, d, fraction)] = initial_overlaps(scene)
    assert (i, partner) == (0, "particle id 1") and d == pytest.approx(0.05 * R)
    run_scene(scene, tmp_path / "mild.h5", progress=False, check_overlaps=True)
    traj = read_trajectory(tmp_path / "mild.h5")
    released = traj.kinetic_energy[-1]
    assert 0.5 * 0.9 ** 2 * 0.5 * K_N * d ** 2 < released < 0.5 * K_N * d ** 2  # pushed apart, never more


# --- exactly on a cell boundary, exactly on the periodic boundary ------------------------------------------

def test_particles_exactly_on_cell_and_periodic_boundaries_find_all_neighbours():
    """R = 2^-10 m and skin = R make the cell 3R and the box 12R exactly: a lattice of spacing 1.5 R puts every
    other bead exactly on a cell face, the first layer at x == lo and one bead at x == hi - ulp."""
    r = 2.0 ** -10
    side = 12 * r
    coords = np.arange(8) * 1.5 * r
    coords[-1] = np.nextafter(side, 0.0)
    particles = [dict(position=(a, b, 3 * r), radius=r) for a in coords for b in coords[:4]]
    text = scene_toml(particles=particles, box=((0, 0, 0), (side, side, side), (True, True, True)), skin=0.5,
                      friction=0.0, tangential="none")
    scene = parse_scene(text)
    x = scene.particles.position
    n = len(x)
    start, index = build_neighbours(x, scene.particles.radius, scene.particles.fixed, np.zeros(3),
                                    np.full(3, side), r, False, np.zeros(1, np.int64), np.zeros(0, np.int64),
                                    np.zeros((0, 3)))[:2]
    listed = {(i, int(j)) for i in range(n) for j in index[start[i]:start[i + 1]]}
    assert all((j, i) in listed for i, j in listed)  # the full list names each pair from both sides
    d = x[:, None] - x[None]
    d -= side * np.rint(d / side)
    dist = np.linalg.norm(d, axis=2)
    brute = {(i, j) for i in range(n) for j in range(n) if i != j and dist[i, j] < 3 * r}
    assert listed == brute and len(brute) > 4 * n


@pytest.mark.parametrize("tiny", [0.0, 1e-20])
def test_a_collision_from_exactly_lo_and_hi_minus_tiny_wraps_and_rebounds(run_numba, tiny):
    """Bead A sits exactly at x == lo, bead B at x == hi - tiny - 2R: they collide through the boundary, e holds,
    momentum holds, and every stored x lies in [lo, hi)."""
    side = 0.02
    e = 0.8
    tau = collision_time(e, MASS / 2, K_N)
    gap = 0.5 * 1.0 * tau / 50
    b = side - tiny - 2 * R - gap
    text = scene_toml(particles=[dict(position=(0.0, 0.01, 0.01), velocity=(-0.5, 0, 0)),
                                 dict(position=(b, 0.01, 0.01), velocity=(0.5, 0, 0))],
                      box=((0, 0, 0), (side, side, side), (True, True, True)), restitution=e, friction=0.3,
                      duration=1.5 * tau, output_interval=tau / 50)
    traj = run_numba(text)
    assert traj.velocity[-1, 0, 0] - traj.velocity[-1, 1, 0] == pytest.approx(e, rel=2e-3)
    np.testing.assert_allclose(traj.velocity[:, :, 0] @ traj.mass, 0.0, atol=1e-15)
    assert traj.position[:, :, 0].min() >= 0.0 and traj.position[:, :, 0].max() < side
    assert traj.image[:, 0, 0].min() == -1  # A crossed lo


def test_a_particle_exactly_on_hi_is_refused():
    text = scene_toml(particles=[dict(position=(0.02, 0.01, 0.01))],
                      box=((0, 0, 0), (0.02, 0.02, 0.02), (True, False, False)))
    with pytest.raises(SceneError, match="outside the periodic box"):
        parse_scene(text)


# --- high-speed impacts -----------------------------------------------------------------------------------

def test_a_20_m_s_impact_on_a_soft_contact_warns_and_still_rebounds_right(tmp_path):
    """d_max = v sqrt(m / k_n) = 0.26 R at 20 m/s, k_n = 1e5: warned (the linear law assumes d << R); the linear
    spring's contact time does not depend on speed, so N and e are unchanged and the bead comes back."""
    scene = parse_scene(plane_impact(0.0, 20.0, e=0.9))
    with pytest.warns(ContactWarning, match="26 % of its radius"):
        run_scene(scene, tmp_path / "soft.h5", progress=False)
    traj = read_trajectory(tmp_path / "soft.h5")
    assert traj.velocity[-1, 0, 1] == pytest.approx(0.9 * 20.0, rel=2e-3)
    assert (traj.position[:, 0, 1] > R - 0.27 * R).all()  # never deeper than the estimate


def test_a_20_m_s_impact_on_a_stiff_contact_is_quiet_and_one_that_would_pass_through_is_refused(tmp_path,
                                                                                                 recwarn):
    run_scene(parse_scene(plane_impact(0.0, 20.0, e=0.9, k_n=2.1e6)), tmp_path / "stiff.h5", progress=False)
    assert not [w for w in recwarn if issubclass(w.category, ContactWarning)]
    assert read_trajectory(tmp_path / "stiff.h5").velocity[-1, 0, 1] == pytest.approx(18.0, rel=2e-3)
    with pytest.raises(SceneError, match="pass through"):
        run_scene(parse_scene(plane_impact(0.0, 100.0, k_n=1e4)), tmp_path / "through.h5", progress=False)
