"""granval verify: the impact benchmarks of Chung & Ooi (2011, tests 1-6) with the linear model, against the closed
forms of the linear spring-dashpot with a Coulomb cap (di Maio & di Renzo 2004), for both engines.

docs/verification-benchmarks.md derives the closed forms. In short, with V_n the incident normal speed, V_c the
incident sliding speed of the contact point, kappa = k_t / k_n = 2/7 and K = m R^2 / I = 5/2 (so that
Omega^2 = kappa (1 + K) = 1), e = 1 and no tangential dashpot:
  Psi = kappa V_c / (mu V_n) before (Psi1) and after (Psi2) the impact, chi = kappa R omega / (mu V_n) the spin,
  history spring:   Psi2 = -Psi1 (|Psi1| <= 1, sticking: the spring gives the slip back reversed), else
                    Psi2 = Psi1 - 2 sign(Psi1) (gross sliding);
  static friction:  Psi2 = 0 (|Psi1| <= 2, rolling at the end), else Psi1 - 2 sign(Psi1) (Coulomb impulse);
  both:             chi2 = chi1 + K / (1 + K) (Psi2 - Psi1) (the spin takes K/(1+K) of the contact point's change).
Sphere-sphere impacts of two equal spheres follow the same curves in the relative quantities (V_c of i over j,
spin sum R (omega_i + omega_j)). Normal impacts (tests 1-3): restitution e exactly and t_c = sqrt(pi^2 + ln^2 e)/w0.

Each sweep is one scene of impacts far apart (one run per engine); the Numba points come from the "paper" laws and
each peer's ("liggghts", "lammps"), the peers' points from LIGGGHTS itself (its hooke/stiffness laws) and LAMMPS
itself (gran/hooke(/history) and wall/gran). Each peer is also set beside the Numba engine running that peer's
documented laws, impact by impact (`same_law`): a peer off its closed form where its documented law, run by the
Numba engine, is on it, and that differs from it beyond round-off, does not run its documented law there
(`peer_faults`: named, like the grazing sweep's gains, not counted as off the closed form).
"""
from __future__ import annotations

import math
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from granval import __version__
from granval.physics import INERTIA_FACTOR, collision_time
from granval.scene import parse_scene

KAPPA = 2.0 / 7.0
K = 1.0 / INERTIA_FACTOR            # m R^2 / I
RADIUS = 0.0015                     # m
DENSITY = 2600.0                    # kg/m^3
K_N = 1.0e5                         # N/m: the paper's stiffness (largest overlap 0.6 % of R at 0.5 m/s)
MU = 0.3
SPEED = 0.5                         # m/s, the incident speed (test 4) or normal speed (tests 5, 6)
SPACING = 0.02                      # m between impacts of one sweep
MASS = DENSITY * 4.0 / 3.0 * math.pi * RADIUS ** 3
# (engine, law variant): the Numba engine with the paper's laws and with each peer's, and the peers themselves
RUNS = (("numba", "paper"), ("numba", "liggghts"), ("liggghts", "liggghts"), ("numba", "lammps"),
        ("lammps", "lammps"))
# One code's law run by another, impact by impact: the like-for-like tests' 1e-8 per frame (relative), in Psi's
# units relative to max(1, |Psi1|) (Psi1 reaches 27 at grazing incidence)
SAME_LAW_TOLERANCE = 1e-8


def psi2_closed(psi1, tangential: str):
    """Psi2 against Psi1 for kappa = 2/7, e = 1 (module docstring)."""
    psi1 = np.asarray(psi1, float)
    limit = 1.0 if tangential == "history" else 2.0
    inside = -psi1 if tangential == "history" else np.zeros_like(psi1)
    return np.where(np.abs(psi1) <= limit, inside, psi1 - 2.0 * np.sign(psi1))


def chi2_closed(chi1, psi1, psi2):
    return np.asarray(chi1) + K / (1.0 + K) * (np.asarray(psi2) - np.asarray(psi1))


def contact_time_closed(e: float, reduced_mass: float) -> float:
    """Eq. 17 with the ln^2 e term: t_c = sqrt(pi^2 + ln^2 e) / w0, w0 = sqrt(k_n / m*)."""
    return collision_time(e, reduced_mass, K_N)


@dataclass(frozen=True)
class Impact:
    """One impact: normal and tangential speeds of the contact's approach and the initial spin (about z)."""
    vn: float
    vt: float
    spin: float = 0.0


def _vec(v) -> str:
    return "[" + ", ".join(repr(float(c)) for c in v) + "]"


def impact_scene(impacts: list[Impact], geometry: str, tangential: str, variant: str, n: float,
                 e: float = 1.0, mu: float = MU) -> str:
    """TOML text: each impact of a sphere on the plane y = 0 ("wall") or of two equal spheres ("pair", the plane far
    below), side by side along x, contact a few steps after the start, run until all have separated.

    Pair impacts: sphere i above j with velocities +-(vt, -vn)/2 and both spins `spin`, so that the relative
    approach is (vt, -vn) and the spin sum 2 R spin. N is that of the impact's own m* (m on a wall, m/2 in a pair).
    `mu`: the friction coefficient (the grazing sweep, studies/grazing.py, takes 0.5).
    """
    m_star = MASS if geometry == "wall" else MASS / 2.0
    tau = contact_time_closed(e, m_star)
    # dt comes from the lightest pair that can meet (m/2 where two beads are, else m against the wall):
    # steps_per_collision is set so that this impact gets N
    lightest = MASS / 2.0 if geometry == "pair" or len(impacts) > 1 else MASS
    n_scene = n * collision_time(e, lightest, K_N) / tau
    vn_max = max(i.vn for i in impacts)
    gap = 3.0 * vn_max * tau / n  # three steps before the first contact
    duration = gap / min(i.vn for i in impacts) + 1.6 * tau
    lines = ["[material]", f"density = {DENSITY!r}", f"restitution = {e!r}", f"friction = {mu!r}",
             "[contact]", f"normal_stiffness = {K_N!r}", f'tangential = "{tangential}"',
             f"tangential_stiffness = {KAPPA * K_N!r}", "tangential_damping = 0.0", f'variant = "{variant}"',
             "[time]", f"steps_per_collision = {n_scene!r}", 'integrator = "verlet"', f"duration = {duration!r}",
             f"output_interval = {duration!r}", "[gravity]", "acceleration = [0.0, 0.0, 0.0]",
             "[[walls.plane]]", f"point = {_vec((0, -1.0 if geometry == 'pair' else 0.0, 0))}",
             "normal = [0.0, 1.0, 0.0]"]
    for k, imp in enumerate(impacts):
        x = k * SPACING
        g = gap * imp.vn / vn_max
        if geometry == "wall":
            bodies = [((x, RADIUS + g, 0.0), (imp.vt, -imp.vn, 0.0))]
        else:
            # placed so that the spheres are aligned along y half way through the contact: the normal turns by
            # +-V_t t_c / 4R about y (symmetrically, so the closed form's fixed normal errs only to second order)
            t0 = g / imp.vn
            lateral = -imp.vt * (t0 + 0.5 * tau)
            vertical = math.sqrt(4.0 * RADIUS ** 2 - (0.5 * imp.vt * tau) ** 2) + imp.vn * t0
            bodies = [((x + 0.5 * lateral, 0.5 * vertical, 0.0), (0.5 * imp.vt, -0.5 * imp.vn, 0.0)),
                      ((x - 0.5 * lateral, -0.5 * vertical, 0.0), (-0.5 * imp.vt, 0.5 * imp.vn, 0.0))]
        for position, velocity in bodies:
            lines += ["[[particles]]", f"position = {_vec(position)}", f"velocity = {_vec(velocity)}",
                      f"angular_velocity = {_vec((0.0, 0.0, imp.spin))}", f"radius = {RADIUS!r}"]
    return "\n".join(lines) + "\n"


def observed(geometry: str, v: np.ndarray, w: np.ndarray, count: int) -> tuple[np.ndarray, np.ndarray]:
    """(normal speed, sliding speed of the contact point, spin term R omega_z) of each impact, relative for pairs.

    With n = +y (from the lower body to the upper one) the sliding velocity is v_x + (R omega)_z (laws.py)."""
    if geometry == "wall":
        vn, vx, spin = v[:count, 1], v[:count, 0], RADIUS * w[:count, 2]
    else:
        vn = v[0:2 * count:2, 1] - v[1:2 * count:2, 1]
        vx = v[0:2 * count:2, 0] - v[1:2 * count:2, 0]
        spin = RADIUS * (w[0:2 * count:2, 2] + w[1:2 * count:2, 2])
    return vn, vx + spin, spin


def run_numba(text: str) -> tuple[np.ndarray, np.ndarray, float]:
    """Final (v, w) of a sweep and the impacts' effective N (tau of its own m* over dt)."""
    from granval.solver.engine import advance, build_model, initial_state
    model = build_model(parse_scene(text))
    state = initial_state(model)
    advance(model, state, model.timestep.total_steps)
    return state.v.copy(), state.w.copy(), model.timestep.dt


def run_peer(engine: str, text: str):
    """The trajectory of a sweep run in LIGGGHTS or LAMMPS (granval's H5MD reader)."""
    from granval.trajectory import read_trajectory
    if engine == "liggghts":
        from granval.liggghts_inputs.runner import run_liggghts as run
    elif engine == "lammps":
        from granval.lammps_inputs.runner import run_lammps as run
    else:
        raise ValueError(f"verify: engine {engine!r} is not one of liggghts, lammps")
    with tempfile.TemporaryDirectory(prefix="granval-verify-") as folder:
        out = Path(folder) / "sweep.h5"
        run(parse_scene(text), out, progress=False)
        return read_trajectory(out)


def run_peer_sweep(engine: str, text: str) -> tuple[np.ndarray, np.ndarray, str]:
    """Final (v, w) of a sweep in LIGGGHTS or LAMMPS, and the engine's version."""
    traj = run_peer(engine, text)
    return traj.velocity[-1], traj.angular_velocity[-1], str(traj.attrs.get("engine_version", "")) or "unknown"


def run_liggghts_sweep(text: str) -> tuple[np.ndarray, np.ndarray]:
    return run_peer_sweep("liggghts", text)[:2]


def oblique_sweeps(psi_count: int = 9) -> dict[str, list[Impact]]:
    """Tests 4-6 as impacts: (4) constant speed, incidence angle 2-88 deg; (5) constant V_n, Psi1 from 0.1 to 4;
    (6) constant V_n and V_t with the initial spin sweeping Psi1 from -3 to 4 (spin against and with the slip)."""
    angles = np.radians(np.linspace(2.0, 88.0, psi_count))
    psi = np.linspace(0.1, 4.0, psi_count)
    vt6 = 1.5 * MU * SPEED / KAPPA  # Psi1 = 1.5 without spin
    psi6 = np.linspace(-3.0, 4.0, psi_count)
    return {
        "4": [Impact(SPEED * math.cos(a), SPEED * math.sin(a)) for a in angles],
        "5": [Impact(SPEED, p * MU * SPEED / KAPPA) for p in psi],
        "6": [Impact(SPEED, vt6, (p * MU * SPEED / KAPPA - vt6) / RADIUS) for p in psi6],
    }


def spin_of(impact: Impact, geometry: str) -> float:
    """The impact's incident spin term (R omega, summed over both spheres of a pair)."""
    return RADIUS * impact.spin * (1.0 if geometry == "wall" else 2.0)


def runs_of(engines) -> list[tuple[str, str]]:
    """The (engine, variant) runs for the engines asked for: the Numba engine with the paper's laws always, with a
    peer's laws where that peer runs (its like-for-like partner; LIGGGHTS' laws always, as before LAMMPS came)."""
    wanted = {"paper", "liggghts"} | ({"lammps"} if "lammps" in engines else set())
    return [(e, v) for e, v in RUNS if (e == "numba" and "numba" in engines and v in wanted) or
            (e != "numba" and e in engines)]


def oblique_rows(engines=("numba", "liggghts", "lammps"), n: float = 50.0, psi_count: int = 9,
                 say=print, runs=None) -> list[dict]:
    """Every oblique point of tests 4-6: both geometries, both tangential models, the Numba engine with the paper's
    and each peer's laws and the peers themselves (`runs_of`, or the (engine, variant) pairs of `runs`), with the
    closed form beside each."""
    rows = []
    runs = runs_of(engines) if runs is None else list(runs)
    for test, impacts in oblique_sweeps(psi_count).items():
        for geometry in ("wall", "pair"):
            for tangential in ("history", "static"):
                for engine, variant in runs:
                    text = impact_scene(impacts, geometry, tangential, variant, n)
                    if engine == "numba":
                        v, w, _ = run_numba(text)
                        version = f"granval {__version__}"
                    else:
                        v, w, version = run_peer_sweep(engine, text)
                    vn, vc, spin = observed(geometry, v, w, len(impacts))
                    for index, (imp, vn2, vc2, spin2) in enumerate(zip(impacts, vn, vc, spin)):
                        scale = KAPPA / (MU * imp.vn)
                        spin1 = spin_of(imp, geometry)
                        psi1, chi1 = scale * (imp.vt + spin1), scale * spin1
                        psi2, chi2 = scale * vc2, scale * spin2
                        closed = float(psi2_closed(psi1, tangential))
                        rows.append(dict(test=test, geometry=geometry, tangential=tangential, engine=engine,
                                         variant=variant, N=n, impact=index, psi1=psi1, psi2=psi2, chi1=chi1, chi2=chi2,
                                         psi2_closed=closed, chi2_closed=float(chi2_closed(chi1, psi1, closed)),
                                         e_n=float(vn2 / imp.vn), engine_version=version))
                    say(f"verify: test {test} {geometry} {tangential} {engine} ({variant}): "
                        f"max |Psi2 - closed| = {max(abs(r['psi2'] - r['psi2_closed']) for r in rows[-len(impacts):]):.3g}")
    return rows


def crossings(overlaps, dt: float) -> list[float]:
    """The times the overlap (one value per step, step 0 first) turns positive and back, each interpolated linearly
    between the steps on either side (the overlap is smooth there)."""
    times = []
    for k in range(1, len(overlaps)):
        previous, d = overlaps[k - 1], overlaps[k]
        if (previous <= 0.0 < d) or (previous > 0.0 >= d):
            times.append(dt * (k - 1 + previous / (previous - d)))
    return times


def normal_scene(geometry: str, e: float, n: float, variant: str, every_step: bool = False) -> str:
    """One normal impact (tests 1-3); `every_step`: a frame after every step (the peers' dumps), at the same dt."""
    from granval.physics import time_step
    text = impact_scene([Impact(SPEED, 0.0)], geometry, "history", variant, n, e)
    if every_step:
        ts = time_step(parse_scene(text))
        interval = next(line for line in text.splitlines() if line.startswith("output_interval = "))
        text = text.replace(interval, f"output_interval = {ts.dt!r}")
        if time_step(parse_scene(text)).dt != ts.dt:
            raise RuntimeError(f"verify: a frame per step changed dt of the {geometry} impact at e = {e}")
    return text


def contact_times(geometry: str, e: float, n: float, variant: str = "paper",
                  engine: str = "numba") -> tuple[float, float]:
    """(measured t_c, restitution) of one normal impact (tests 1-3) in `engine` (numba, liggghts or lammps), the
    contact's start and end interpolated between the steps on either side."""
    from granval.physics import time_step

    def overlap(x):
        return RADIUS - x[0, 1] if geometry == "wall" else 2.0 * RADIUS - (x[0, 1] - x[1, 1])
    if engine == "numba":
        from granval.solver.engine import advance, build_model, initial_state
        model = build_model(parse_scene(normal_scene(geometry, e, n, variant)))
        state = initial_state(model)
        dt = model.timestep.dt
        overlaps = [overlap(state.x)]
        for _ in range(model.timestep.total_steps):
            advance(model, state, 1)
            overlaps.append(overlap(state.x))
        v_end, w_end = state.v, state.w
    else:
        text = normal_scene(geometry, e, n, variant, every_step=True)
        dt = time_step(parse_scene(text)).dt
        traj = run_peer(engine, text)
        overlaps = [overlap(x) for x in traj.position]
        v_end, w_end = traj.velocity[-1], traj.angular_velocity[-1]
    times = crossings(overlaps, dt)
    vn, _, _ = observed(geometry, v_end, w_end, 1)
    if len(times) != 2:
        raise RuntimeError(f"verify: the {geometry} impact at e = {e} in {engine} ({variant}) did not start and end "
                           f"once ({times})")
    return times[1] - times[0], float(vn[0] / SPEED)


def normal_rows(n: float = 50.0, restitutions=(1.0, 0.9, 0.7, 0.5, 0.3), engines=("numba",)) -> list[dict]:
    """Tests 1-3: normal impacts sphere-sphere and sphere-wall, elastic and damped: the Numba engine with the
    paper's laws, and with each peer's beside that peer where it runs."""
    runs = [("numba", "paper")] + [r for r in RUNS if r[1] != "paper" and r[1] in engines]
    rows = []
    for engine, variant in runs:
        for geometry in ("pair", "wall"):
            for e in restitutions:
                t_c, e_measured = contact_times(geometry, e, n, variant, engine)
                m_star = MASS if geometry == "wall" else MASS / 2.0
                rows.append(dict(test="1" if geometry == "pair" else ("2" if e == 1.0 else "3"), geometry=geometry,
                                 engine=engine, variant=variant, e=e, e_measured=e_measured, contact_time=t_c,
                                 contact_time_closed=contact_time_closed(e, m_star), N=n))
    return rows


def tolerance(n: float, variant: str, engine: str) -> float:
    """Allowed |Psi2 - closed form| at N steps per contact.

    Verlet's error in Psi2 is O(1/N^2) away from the stick-slip transition, but the onset of sliding inside a step
    makes it O(1/N) at the kinks (|Psi1| = 1 for the spring, 2 for static friction): 8/N covers both (measured:
    docs/verification-benchmarks.md). The "liggghts" laws (and LIGGGHTS) take lever arms R - d/2: their torque is
    low by up to d_max/2R (0.3 % here), a few thousandths of Psi more.
    """
    base = 8.0 / n
    return base + (0.02 if variant == "liggghts" or engine == "liggghts" else 0.0)


# Law variants whose dashpots see Verlet's half-step velocity (docs/lammps.md, docs/liggghts.md)
HALF_STEP_DASHPOT = ("liggghts", "lammps")


def normal_tolerance(n: float, e: float = 1.0, variant: str = "paper") -> float:
    """Allowed relative error of t_c (tests 1-3): Verlet errs by O(1/N^2); 3/N^2 is 1.2e-3 at N = 50.

    A dashpot that sees the half-step velocity lags by tau = dt/2: -c v(t - tau) = -c v + c tau a, a mass lowered
    by c tau, so w_d rises and t_c falls by gamma tau (1 - gamma^2/w_d^2) relative, gamma = -ln e / t_c, i.e. by
    up to |ln e| / 2N (1.2 % at e = 0.3, N = 50): that first-order term is added for those laws."""
    delay = -math.log(e) / (2.0 * n) if variant in HALF_STEP_DASHPOT and e < 1.0 else 0.0
    return delay + 3.0 / n ** 2


def restitution_tolerance(n: float, e: float) -> float:
    """Allowed relative error of e: the unclipped dashpot's force jumps, to eta_n V_n at the onset and from
    -eta_n e V_n at the end, inside a step; Verlet's kicks misplace each by up to half a step, dt/2: a velocity error
    up to zeta w0 dt V_n (onset) and zeta w0 dt e V_n (end), zeta w0 dt = -ln e / N. Relative to e V_n:
    -ln e (1 + 1/e) / N (4.2 % at e = 0.5, N = 50; O(1/N), unlike t_c), plus 3/N^2."""
    first = -math.log(e) * (1.0 + 1.0 / e) / n if e < 1.0 else 0.0
    return first + 3.0 / n ** 2


def off_closed_form(oblique: pd.DataFrame) -> pd.Series:
    """Per oblique point: |Psi2 - closed| or |chi2 - closed| beyond its tolerance."""
    tol = np.array([tolerance(r.N, r.variant, r.engine) for r in oblique.itertuples()])
    return ((oblique.psi2 - oblique.psi2_closed).abs() > tol) | ((oblique.chi2 - oblique.chi2_closed).abs() > tol)


GROUP = ["engine", "variant", "tangential", "geometry"]


def same_law(oblique: pd.DataFrame) -> pd.DataFrame:
    """Each peer's oblique points beside the Numba engine's running that peer's laws (the same variant, test,
    geometry, model and impact): the peer's rows with psi2_numba, chi2_numba and `law_difference`, the larger of
    |Psi2 - Psi2_numba| and |chi2 - chi2_numba| over max(1, |Psi1|)."""
    table = oblique.copy()
    if "impact" not in table:    # a table written before the column was: impacts in sweep order
        table["impact"] = table.groupby(["test"] + GROUP, sort=False).cumcount()
    key = ["test", "geometry", "tangential", "variant", "impact"]
    own = table[table.engine == "numba"][key + ["psi2", "chi2"]]
    both = table[table.engine != "numba"].merge(own, on=key, suffixes=("", "_numba"))
    both["law_difference"] = np.maximum((both.psi2 - both.psi2_numba).abs(),
                                        (both.chi2 - both.chi2_numba).abs()) / np.maximum(1.0, both.psi1.abs())
    return both


def peer_faults(oblique: pd.DataFrame) -> list[dict]:
    """The peers' groups (engine, laws, model, geometry) with points off their closed form where the Numba engine
    running the peer's documented laws has none and the peer differs from it beyond SAME_LAW_TOLERANCE: the peer
    does not run its documented law there. Each with what was measured (largest errors against the closed form
    and the same law, and how far the impact changed Psi and chi at all)."""
    off = oblique.assign(off=off_closed_form(oblique))
    faults = []
    both = same_law(oblique)
    for (engine, variant, tangential, geometry), g in both.groupby(GROUP, sort=False):
        own = off[(off.engine == "numba") & (off.variant == variant) & (off.tangential == tangential)
                  & (off.geometry == geometry)]
        mine = off[(off.engine == engine) & (off.variant == variant) & (off.tangential == tangential)
                   & (off.geometry == geometry)]
        if not mine.off.any() or own.empty or own.off.any() or g.law_difference.max() <= SAME_LAW_TOLERANCE:
            continue
        version = str(mine.engine_version.iloc[0]) if "engine_version" in mine else "unknown"
        faults.append(dict(engine=engine, version=version, variant=variant, tangential=tangential, geometry=geometry,
                           points=len(mine), off=int(mine.off.sum()),
                           error=float((mine.psi2 - mine.psi2_closed).abs().max()),
                           spin_error=float((mine.chi2 - mine.chi2_closed).abs().max()),
                           law_difference=float(g.law_difference.max()),
                           psi_change=float((mine.psi2 - mine.psi1).abs().max()),
                           chi_change=float((mine.chi2 - mine.chi1).abs().max())))
    return faults


def fault_line(f: dict) -> str:
    return (f"{f['engine']} {f['version']} ({f['tangential']}, {f['geometry']}): {f['off']} of {f['points']} impacts "
            f"off the closed form (|Psi2 error| up to {f['error']:.3g}, |chi2 error| up to {f['spin_error']:.3g}) "
            f"where the Numba engine running its documented laws is on it; {f['engine']} differs from that law by "
            f"up to {f['law_difference']:.3g} (Psi units over max(1, |Psi1|)); its impacts change Psi by at most "
            f"{f['psi_change']:.3g} and chi by at most {f['chi_change']:.3g}")


def check(oblique: pd.DataFrame, normal: pd.DataFrame) -> list[str]:
    """One line per point outside its tolerance (empty: every point sits on its closed form), except the points of
    a peer's group that `peer_faults` names (the peer not running its documented law: a finding, not a failure)."""
    bad = []
    faulty = {tuple(f[k] for k in GROUP) for f in peer_faults(oblique)} if len(oblique) else set()
    for r in oblique.itertuples():
        if (r.engine, r.variant, r.tangential, r.geometry) in faulty:
            continue
        tol = tolerance(r.N, r.variant, r.engine)
        if abs(r.psi2 - r.psi2_closed) > tol or abs(r.chi2 - r.chi2_closed) > tol:
            bad.append(f"test {r.test} {r.geometry} {r.tangential} {r.engine} ({r.variant}) Psi1 = {r.psi1:.3f}: "
                       f"Psi2 = {r.psi2:.4f}, closed form {r.psi2_closed:.4f}; chi2 = {r.chi2:.4f}, closed form "
                       f"{r.chi2_closed:.4f} (tolerance {tol:.3g})")
    for r in normal.itertuples():
        variant = getattr(r, "variant", "paper")
        for name, value, closed, tol in (("t_c", r.contact_time, r.contact_time_closed,
                                          normal_tolerance(r.N, r.e, variant)),
                                         ("e", r.e_measured, r.e, restitution_tolerance(r.N, r.e))):
            if abs(value / closed - 1.0) > tol:
                engine = f" {r.engine} ({r.variant})" if hasattr(r, "engine") else ""
                bad.append(f"test {r.test} {r.geometry}{engine} e = {r.e}: {name} = {value:.6g}, closed form "
                           f"{closed:.6g} (relative tolerance {tol:.3g})")
    return bad


def figures(oblique: pd.DataFrame, out_dir: Path) -> list[Path]:
    """Per geometry and tangential model: Psi2 and chi2 against Psi1, closed form as lines, engines as points."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    paths = []
    style = {("numba", "paper"): ("o", "#1f77b4", "Numba, paper laws"),
             ("numba", "liggghts"): ("s", "#2ca02c", "Numba, LIGGGHTS laws"),
             ("liggghts", "liggghts"): ("x", "#d62728", "LIGGGHTS"),
             ("numba", "lammps"): ("^", "#9467bd", "Numba, LAMMPS laws"),
             ("lammps", "lammps"): ("D", "#ff7f0e", "LAMMPS")}
    for (geometry, tangential), group in oblique.groupby(["geometry", "tangential"], sort=False):
        fig, axes = plt.subplots(1, 2, figsize=(10, 4))
        line = np.linspace(-8.0, 8.0, 801)  # (test 4 at grazing incidence reaches Psi1 = 27: off the plot)
        axes[0].plot(line, psi2_closed(line, tangential), "k-", lw=1, label="closed form")
        for (engine, variant), points in group.groupby(["engine", "variant"], sort=False):
            marker, colour, label = style[(engine, variant)]
            for test, sub in points.groupby("test"):
                face = colour if test != "6" else "none"
                axes[0].plot(sub.psi1, sub.psi2, marker, color=colour, mfc=face, ms=5, ls="none",
                             label=f"{label}, test {test}")
                axes[1].plot(sub.psi1, sub.chi2 - sub.chi1, marker, color=colour, mfc=face, ms=5, ls="none")
        axes[1].plot(line, K / (1 + K) * (psi2_closed(line, tangential) - line), "k-", lw=1)
        axes[0].set(xlabel="Psi1 = kappa V_c / (mu V_n)", ylabel="Psi2 (rebound)",
                    title=f"{geometry}: {tangential} - tangential rebound")
        axes[1].set(xlabel="Psi1", ylabel="chi2 - chi1 = kappa R (w2 - w1) / (mu V_n)",
                    title=f"{geometry}: {tangential} - rebound spin")
        axes[0].legend(fontsize=6, ncol=2)
        for ax in axes:
            ax.grid(alpha=0.3)
            ax.set_xlim(-8.0, 8.0)
        axes[0].set_ylim(-7.0, 7.0)
        fig.tight_layout()
        path = out_dir / f"verify-{geometry}-{tangential}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        paths.append(path)
    return paths


def normal_same_law(normal: pd.DataFrame) -> pd.DataFrame:
    """Each peer's normal impacts beside the Numba engine's with that peer's laws (the same geometry and e): the
    relative differences of t_c and e."""
    if "engine" not in normal:
        return pd.DataFrame()
    own = normal[normal.engine == "numba"][["geometry", "variant", "e", "contact_time", "e_measured"]]
    both = normal[normal.engine != "numba"].merge(own, on=["geometry", "variant", "e"], suffixes=("", "_numba"))
    both["contact_time_difference"] = (both.contact_time / both.contact_time_numba - 1.0).abs()
    both["e_difference"] = (both.e_measured / both.e_measured_numba - 1.0).abs()
    return both


def run_verify(out_dir: Path, *, n: float = 50.0, psi_count: int = 9, liggghts: bool = True, lammps: bool = True,
               say=print) -> list[str]:
    """Tests 1-6 in every engine asked for: oblique.csv, normal.csv and the figures in out_dir; returns the points
    off their closed form (a peer's group `peer_faults` names is said, not returned)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    engines = ("numba",) + ("liggghts",) * liggghts + ("lammps",) * lammps
    oblique = pd.DataFrame(oblique_rows(engines, n, psi_count, say))
    normal = pd.DataFrame(normal_rows(n, engines=engines))
    oblique.to_csv(out_dir / "oblique.csv", index=False)
    normal.to_csv(out_dir / "normal.csv", index=False)
    figures(oblique, out_dir)
    bad = check(oblique, normal)
    worst = normal.assign(t=(normal.contact_time / normal.contact_time_closed - 1).abs(),
                          e_err=(normal.e_measured / normal.e - 1).abs())
    for (engine, variant), g in worst.groupby(["engine", "variant"], sort=False):
        at = g.t.idxmax()
        say(f"verify: tests 1-3, {engine} ({variant}): largest relative error of t_c {g.t.max():.2e} (e = "
            f"{g.e[at]:g}, tolerance there {normal_tolerance(n, g.e[at], variant):.2e}), of e {g.e_err.max():.2e} "
            f"(N = {n:g})")
    for (engine, variant), g in same_law(oblique).groupby(["engine", "variant"], sort=False):
        say(f"verify: tests 4-6, {engine} against the Numba engine with its laws: largest difference "
            f"{g.law_difference.max():.2e} (like for like: {SAME_LAW_TOLERANCE:g})")
    for line in map(fault_line, peer_faults(oblique)):
        say(f"verify: not its documented law: {line}")
    say(f"verify: tests 4-6: {len(oblique)} impacts, {len(bad)} off their closed form; written to {out_dir}")
    return bad
