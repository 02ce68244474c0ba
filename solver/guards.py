"""Guards around a run: initial overlaps, impacts too fast for the contact law, and runaway energy.

- `initial_overlaps` / `check_initial_overlaps`: a bad packing (overlap deeper than DEEP_OVERLAP of the smaller
  radius) is refused before a step is taken, naming the particles and the overlap. Such an overlap stores
  0.5 k_n d^2 and releases it at about d w_n (metres per second for glass): the "explosion" is not physics.
- `impact_warnings`: a particle at speed v reaches a peak overlap d = v sqrt(m/k_n) on a wall (undamped linear
  spring). Above FAST_OVERLAP of R the linear law (d << R) is stretched: warned. At d >= R it would pass through
  a segment or a smaller partner: refused.
- `EnergyGuard`: kinetic energy can only come from the initial kinetic and elastic energy and the work of gravity
  (contacts and drag dissipate, walls do not move). A run whose kinetic energy exceeds RUNAWAY_FACTOR times that
  budget, or turns non-finite, is unstable and is stopped.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from granval.physics import particle_masses
from granval.scene import Scene, SceneError

from .geometry import plane_contact, segment_contact

DEEP_OVERLAP = 0.1      # refuse initial overlaps deeper than this fraction of the smaller radius
FAST_OVERLAP = 0.1      # warn when a particle's speed gives a peak overlap above this fraction of its radius
# Physical runs stay below 1 x budget. RK2 gains about x 2.7 after 300 bounces at N = 20 (docs/verification.md) and must
# not trip the guard; an instability grows geometrically (x |G|^2 per step) and passes x 10 within a few steps.
RUNAWAY_FACTOR = 10.0


class ContactWarning(UserWarning):
    """The scene runs, but a contact will be stretched beyond what the linear law describes well."""


def _box_len(scene: Scene) -> tuple[np.ndarray, np.ndarray]:
    if scene.box is None:
        return np.zeros(3), np.zeros(3)
    return scene.box.lo.copy(), np.where(scene.box.periodic, scene.box.hi - scene.box.lo, 0.0)


@njit(cache=True)
def _wall_overlaps(x, radius, planes, segments):
    """(n, walls) overlaps of every particle with every plane and segment (<= 0: no contact)."""
    n_planes = planes.shape[0]
    out = np.zeros((x.shape[0], n_planes + segments.shape[0]))
    for i in range(x.shape[0]):
        for k in range(n_planes):
            out[i, k] = plane_contact(x[i, 0], x[i, 1], x[i, 2], radius[i], planes[k])[0]
        for k in range(segments.shape[0]):
            out[i, n_planes + k] = segment_contact(x[i, 0], x[i, 1], x[i, 2], radius[i], segments[k])[0]
    return out


def initial_overlaps(scene: Scene) -> list[tuple[int, str, float, float]]:
    """Every overlapping contact at the start: (particle id i, partner label, overlap d in m, d / smaller radius).

    Each pair once, as the solver lists it: i < j for two free particles, i the free one beside a fixed one (two
    fixed particles never touch in a run). The pairs come from a k-d tree (`close_pairs`), not from the solver's
    cell list: the guard compiles nothing, so a first run's list builder compiles beside the force kernel
    (`solver/startup.py`) instead of before it, and `granval plan` answers in a second or two.
    """
    from .geometry import plane_rows, segment_rows
    p = scene.particles
    x, r, fixed = p.position, p.radius, p.fixed
    box_lo, box_len = _box_len(scene)
    i, j = close_pairs(x, 2.0 * float(r.max()) if len(r) else 0.0, box_lo, box_len)
    keep = ~(fixed[i] & fixed[j])
    i, j = i[keep], j[keep]
    i, j = np.where(fixed[i], j, i), np.where(fixed[i], i, j)  # the free one first
    d = x[i] - x[j]
    periodic = box_len > 0.0
    d[:, periodic] -= box_len[periodic] * np.rint(d[:, periodic] / box_len[periodic])
    overlap = r[i] + r[j] - np.linalg.norm(d, axis=1)
    found = [(int(a), f"particle id {int(b)}", float(o), float(o / min(r[a], r[b])))
             for a, b, o in zip(i, j, overlap) if o > 0.0]
    if scene.planes or scene.segments:
        walls = _wall_overlaps(x, r, plane_rows(scene.planes), segment_rows(scene.segments))
        names = [f"[[walls.plane]] #{k + 1}" for k in range(len(scene.planes))]
        names += [f"[[walls.segment]] #{k + 1}" for k in range(len(scene.segments))]
        for a, k in zip(*np.nonzero((walls > 0.0) & ~fixed[:, None])):
            found.append((int(a), names[k], float(walls[a, k]), float(walls[a, k] / r[a])))
    return found


def close_pairs(x: np.ndarray, cutoff: float, box_lo: np.ndarray, box_len: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(i, j), i < j: every pair of particles no farther apart than `cutoff` (the minimum image along the axes
    where box_len > 0), sorted by i then j. A periodic axis is the k-d tree's own torus; an open axis gets a torus
    longer than the particles' extent plus the cutoff, so that no pair meets across it."""
    from scipy.spatial import cKDTree
    n = len(x)
    if n < 2:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    periodic = box_len > 0.0
    lo = np.where(periodic, box_lo, x.min(axis=0))
    extent = x.max(axis=0) - x.min(axis=0)
    size = np.where(periodic, box_len, 2.0 * (extent + cutoff) + 1.0)
    shifted = np.mod(x - lo, size)
    shifted[shifted >= size] = 0.0  # a round-off of -tiny mod L gives L itself, which the tree refuses
    pairs = cKDTree(shifted, boxsize=size).query_pairs(cutoff, output_type="ndarray")
    pairs = pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]
    return pairs[:, 0].astype(np.int64), pairs[:, 1].astype(np.int64)


def check_initial_overlaps(scene: Scene, limit: float = DEEP_OVERLAP):
    """SceneError naming the deepest initial overlaps when any exceeds `limit` of the smaller radius."""
    deep = sorted((o for o in initial_overlaps(scene) if o[3] > limit), key=lambda o: -o[3])
    if not deep:
        return
    shown = "; ".join(f"[[particles]] #{i + 1} (id {i}) and {partner}: overlap {d:.4g} m = {100 * f:.1f} % "
                      f"of the smaller radius" for i, partner, d, f in deep[:5])
    more = f" (and {len(deep) - 5} more)" if len(deep) > 5 else ""
    raise SceneError(f"{scene.source}: {len(deep)} initial overlap(s) deeper than {100 * limit:g} % of the "
                     f"smaller radius: {shown}{more}. A deep overlap releases 0.5 k_n d^2 as a burst of speed; "
                     "fix the packing (spread the particles) before running")


def impact_warnings(scene: Scene) -> list[str]:
    """Warnings for initial speeds whose peak wall overlap v sqrt(m/k_n) exceeds FAST_OVERLAP R; SceneError at R."""
    p = scene.particles
    free = ~p.fixed
    if not free.any():
        return []
    mass = particle_masses(scene)
    with np.errstate(over="ignore"):  # absurd speeds overflow to inf, which is refused below
        speed = np.linalg.norm(p.velocity, axis=1)
        ratio = np.where(free, speed * np.sqrt(mass / scene.contact.normal_stiffness) / p.radius, 0.0)
    k = int(np.argmax(ratio))
    if ratio[k] >= 1.0:
        raise SceneError(f"{scene.source}: [[particles]] #{k + 1} moves at {speed[k]:.4g} m/s: hitting a wall it "
                         f"would overlap by {ratio[k]:.2f} radii (d = v sqrt(m/k_n)) and pass through; "
                         "raise [contact] normal_stiffness or lower the speed")
    if ratio[k] > FAST_OVERLAP:
        return [f"[[particles]] #{k + 1} moves at {speed[k]:.4g} m/s: its peak overlap on impact is about "
                f"{100 * ratio[k]:.0f} % of its radius (d = v sqrt(m/k_n)); the linear law assumes d << R, "
                "consider a larger [contact] normal_stiffness"]
    return []


class EnergyGuard:
    """Stops runs whose kinetic energy leaves the budget KE_0 + E_elastic,0 + W_gravity(t).

    W_gravity(t) = sum_i m_i g . (x_i(t) - x_i(0)) over the scene's free particles, with periodic image counts, is
    exact, so the budget follows a falling bed or an accelerating channel flow (a bead a [sink] removed counts at
    its parking place: `gravity_work`). `floor` (the energy of lifting every
    particle by the smallest radius) keeps round-off in a resting scene from counting.
    """

    def __init__(self, budget0: float, floor: float, x0: np.ndarray):
        self.budget0 = budget0
        self.floor = floor
        self.x0 = x0

    @classmethod
    def for_scene(cls, scene: Scene, kinetic0: float) -> "EnergyGuard":
        k_n = scene.contact.normal_stiffness
        elastic0 = sum(0.5 * k_n * d * d for _, _, d, _ in initial_overlaps(scene))
        mass = particle_masses(scene)[~scene.particles.fixed]
        floor = float(mass.sum() * np.linalg.norm(scene.gravity) * scene.particles.radius.min())
        return cls(kinetic0 + elastic0, max(floor, 1e-300), scene.particles.position.copy())

    def gravity_work(self, model, state) -> float:
        """Over the scene's free beads, those a [sink] removed among them at their parking place: gravity's work on
        a removed bead down to there exceeds its work down to the removal, so removal can only loosen the bound
        (the removed beads' kinetic energy leaves the free beads' sum)."""
        free = ~model.scene.particles.fixed
        moved = state.x + state.image * model.box_len - self.x0
        return float(np.sum(model.mass[free] * (moved[free] @ model.gravity)))

    def problem(self, model, state, kinetic: float) -> str | None:
        """None while the state is sane, else what is wrong (non-finite values or runaway energy)."""
        bad = ~np.isfinite(state.x).all(axis=1) | ~np.isfinite(state.v).all(axis=1)
        if len(state.w):
            bad |= ~np.isfinite(state.w).all(axis=1)
        if bad.any():
            return f"non-finite position or velocity of particle ids {np.flatnonzero(bad)[:10].tolist()}"
        budget = self.budget0 + max(self.gravity_work(model, state), 0.0)
        if not math.isfinite(kinetic) or kinetic > RUNAWAY_FACTOR * budget + self.floor:
            e = model.mass * np.sum(state.v ** 2, axis=1)
            hot = np.argsort(-np.where(model.fixed, -1.0, e))[:5].tolist()
            return (f"runaway kinetic energy {kinetic:.4g} J > {RUNAWAY_FACTOR:g} x the budget {budget:.4g} J "
                    f"(initial kinetic + elastic energy + work of gravity); fastest particle ids {hot}")
        return None
