"""Render a scene into a folder that LAMMPS runs with plain `lmp -in explicit.in` from inside it.

The deck (explicit.in, package data) is generic; the scene goes into params.in (index variables), walls.in
(wall/gran and wall/gran/region fixes) and particles.data (read_data with Atoms + Velocities). Numbers are
written with repr(), i.e. the shortest text that reads back to the same double.
"""
from __future__ import annotations

from dataclasses import dataclass
from importlib import resources
from itertools import permutations
from pathlib import Path

import numpy as np

from granval.external import deck_domain
from granval.physics import STATIC_GAMMAT, lammps_gammas, time_step
from granval.scene import Scene, SceneError

DECK = "explicit.in"
DUMP_FILE = "frames.dump"
FREE_TYPE, FROZEN_TYPE = 1, 2
# A segment is a prism region this thin (a fraction of the smallest radius) behind the scene's plate: the Numba
# engine's plate has no thickness; the prism's rim is this far from the plate's edge.
PLATE_THICKNESS = 1e-3
# LAMMPS' wall fixes (GranularModel::define_classic_model) store the tangential damping as gammat / gamman, so a
# wall of restitution 1 (gamman = 0) computes 0/0 and its forces are NaN. Such a wall takes this rate instead: its
# normal dashpot (m* gamman v_n, under 1e-200 N) is below the round-off of any contact force, and gammat / gamman
# stays finite for every gammat up to 1e100.
WALL_GAMMAN_FLOOR = 1e-200


class LammpsError(SceneError):
    """LAMMPS is missing, cannot express the scene, or failed; the message says which and why."""


@dataclass(frozen=True)
class Rendered:
    folder: Path
    deck: str
    steps: int
    steps_per_frame: int
    dt: float
    pair_style: str                   # gran/hooke or gran/hooke/history
    model_differences: tuple[str, ...]
    segment_steps: int = 0            # a restart file after every segment (explicit.in)
    processors: tuple = ("*", "*", "*")


def _num(x) -> str:
    return repr(float(x))


def model_differences(scene: Scene) -> list[str]:
    """What LAMMPS computes differently from the scene as written (empty for variant "lammps", verlet)."""
    notes = []
    c = scene.contact
    if c.variant != "lammps":
        notes.append(f'variant "{c.variant}" is run with LAMMPS gran/hooke laws: normal damping m_eff*gamman with '
                     "gamman from the mean particle, lever arms R, dashpots that see Verlet's half-step velocity")
        if c.tangential == "history":
            notes.append("LAMMPS gran/hooke/history projects the history spring onto the tangent plane (length not "
                         "kept) and caps spring + dashpot at mu|F_n|; eta_t is mapped to gammat = eta_t/m_eff of "
                         "the mean particle")
        if c.tangential == "static":
            notes.append(f"static friction is gran/hooke with gammat = {STATIC_GAMMAT:g}: "
                         "F_t = -min(m_eff gammat |v_t|, mu |F_n|) t")
    if c.tangential == "history" and scene.material.friction > 0.0 and (scene.planes or scene.segments):
        notes.append("this LAMMPS build's wall/gran hooke/history scales the walls' tangential spring by the contact "
                     "radius sqrt(d R) (docs/lammps.md): against walls the spring is far weaker than k_t")
    if scene.segments:
        notes.append(f"each segment is a prism region {PLATE_THICKNESS:g} R_min thick behind the plate (its rim, "
                     "not a zero-thickness edge, meets beads at the plate's edges)")
    if scene.time.integrator == "rk2":
        notes.append('integrator "rk2" is not available in LAMMPS: run with velocity Verlet (fix nve/sphere)')
    return notes


def _pair_style(scene: Scene) -> tuple[str, float]:
    """(pair style, friction): mu = 0 or "none" becomes gran/hooke with mu = 0, exactly zero F_t."""
    mu = scene.material.friction
    if scene.contact.tangential == "none" or mu == 0.0:
        return "gran/hooke", 0.0
    if scene.contact.tangential == "static":
        return "gran/hooke", mu
    return "gran/hooke/history", mu


def processor_grid(position: np.ndarray, lo, hi, ranks: int) -> tuple[int, int, int]:
    """The `processors` grid Px Py Pz = ranks whose busiest equal sub-box holds the fewest of the initial
    particles (ties: the least cut area). LAMMPS' own default minimises the cut area of the box alone, which
    puts a bed at the bottom of a tall periodic channel on one rank."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    length = hi - lo
    grids = [(px, py, ranks // (px * py)) for px in range(1, ranks + 1) if ranks % px == 0
             for py in range(1, ranks // px + 1) if (ranks // px) % py == 0]

    def busiest(g):
        cell = np.clip(np.floor((position - lo) / length * g).astype(np.int64), 0, np.asarray(g) - 1)
        flat = (cell[:, 0] * g[1] + cell[:, 1]) * g[2] + cell[:, 2]
        return int(np.bincount(flat, minlength=int(np.prod(g))).max())

    area = lambda g: sum((g[a] - 1) * length[(a + 1) % 3] * length[(a + 2) % 3] for a in range(3))
    return min(grids, key=lambda g: (busiest(g), area(g), g))


def segment_prism(seg, beads_side: np.ndarray, thickness: float) -> tuple[np.ndarray, np.ndarray, float, float, float]:
    """The parallelepiped a LAMMPS `region prism` describes, spanned by the segment's two edges and a thickness
    vector along one axis pointing away from `beads_side` (a point on the beads' side of the plate).

    A prism is origin + u a + v b + w c with a = (xhi-xlo, 0, 0), b = (xy, yhi-ylo, 0), c = (xz, yz, zhi-zlo):
    the three vectors are assigned to a, b, c and flipped (the origin moving to the vector's far end) until they
    have that form. Returns (lo, hi, xy, xz, yz), or raises LammpsError when no axis gives that form.
    """
    e1, e2 = np.asarray(seg.edge1, float), np.asarray(seg.edge2, float)
    normal = np.cross(e1, e2)
    normal /= np.linalg.norm(normal)
    away = -normal if float(normal @ (beads_side - seg.corner)) >= 0.0 else normal

    def clean(v):
        v = np.array(v, float)
        v[np.abs(v) <= 1e-12 * np.linalg.norm(v)] = 0.0
        return v

    for axis in np.argsort(-np.abs(away)):
        if abs(away[axis]) < 0.1:
            continue
        tau = np.zeros(3)
        tau[axis] = thickness * np.sign(away[axis])
        for a, b, c in permutations([clean(e1), clean(e2), tau]):
            if a[1] != 0.0 or a[2] != 0.0 or a[0] == 0.0 or b[2] != 0.0 or b[1] == 0.0 or c[2] == 0.0:
                continue
            origin = np.array(seg.corner, float)
            vectors = []
            for v, slot in ((a, 0), (b, 1), (c, 2)):
                if v[slot] < 0.0:
                    origin, v = origin + v, -v
                vectors.append(v)
            a, b, c = vectors
            lo = origin
            hi = origin + np.array([a[0], b[1], c[2]])
            return lo, hi, float(b[0]), float(c[0]), float(c[1])
    raise LammpsError(f"segment at {np.asarray(seg.corner).tolist()}: edges {e1.tolist()} and {e2.tolist()} give no "
                      "LAMMPS prism region (one edge must lie along x, y or z, or in a plane through one of them); "
                      "use a plane or an axis-aligned segment")


def _facing_pairs(scene: Scene, periodic) -> dict[int, tuple[int, float, float]]:
    """{k: (axis, lo, hi)} for planes k, k + 1 that face each other across one non-periodic axis, more than a
    diameter apart: one `fix wall/gran ... Xplane lo hi` holds both. Each fix loops over every bead each step, and
    a bead can touch only the nearer of two such walls, which is the one this fix takes: the same force, added in
    the same order among the other walls' (the two are next to each other in the list), at half the loops."""
    pairs = {}
    gap = 2.0 * float(scene.particles.radius.max()) if len(scene.particles.radius) else 0.0
    planes = scene.planes
    for k in range(len(planes) - 1):
        if k - 1 in pairs:
            continue
        first, second = planes[k], planes[k + 1]
        axes = [np.flatnonzero(np.abs(p.normal) > 0.0) for p in (first, second)]
        if len(axes[0]) != 1 or len(axes[1]) != 1 or axes[0][0] != axes[1][0] or periodic[int(axes[0][0])]:
            continue
        a = int(axes[0][0])
        if first.normal[a] * second.normal[a] >= 0.0:
            continue
        lo, hi = sorted((first, second), key=lambda p: -p.normal[a])
        lo, hi = lo.point[a], hi.point[a]
        if hi - lo > gap:
            pairs[k] = (a, float(lo), float(hi))
    return pairs


def _walls_text(scene: Scene, thickness: float, periodic=(False, False, False)) -> str:
    """walls.in: axis-aligned planes as `fix wall/gran ... Xplane` (two facing ones in one fix: `_facing_pairs`),
    except across a periodic axis (which
    `fix wall/gran` refuses: "Cannot use wall in periodic dimension"), and other planes as plane regions,
    segments as thin prism regions (`fix wall/gran/region`); each with the particle-wall coefficients."""
    lines = ["# walls of the scene, rendered by granval; the particle-wall coefficients (_pw; gamman_wall is "
             f"gamman_pw, or {WALL_GAMMAN_FLOOR:g} where that is 0: the fixes divide gammat by it)", ""]
    law = "${pair_style_wall} ${k_n} ${k_t} ${gamman_wall} ${gammat_pw} ${mu} 1"
    free = scene.particles.position[~scene.particles.fixed]
    centre = free.mean(axis=0) if len(free) else np.zeros(3)
    paired = _facing_pairs(scene, periodic)
    for k, plane in enumerate(scene.planes):
        name = f"plane_{k + 1}"
        axis = np.flatnonzero(np.abs(plane.normal) > 0.0)
        if k - 1 in paired:
            continue
        if k in paired:
            a, lo, hi = paired[k]
            lines.append(f"# {name} holds planes {k + 1} and {k + 2}: facing walls, one fix (a bead meets the nearer)")
            lines.append(f"fix {name} free wall/gran {law} {'xyz'[a]}plane {_num(lo)} {_num(hi)}")
        elif len(axis) == 1 and not periodic[int(axis[0])]:
            a = int(axis[0])
            at = _num(plane.point[a])
            bounds = f"{at} NULL" if plane.normal[a] > 0.0 else f"NULL {at}"
            lines.append(f"fix {name} free wall/gran {law} {'xyz'[a]}plane {bounds}")
        else:
            p, n = plane.point, plane.normal
            lines.append(f"region {name} plane {' '.join(_num(v) for v in p)} {' '.join(_num(v) for v in n)} "
                         "side in units box")
            lines.append(f"fix {name} free wall/gran/region {law} region {name}")
    for k, seg in enumerate(scene.segments):
        name = f"segment_{k + 1}"
        lo, hi, xy, xz, yz = segment_prism(seg, centre, thickness)
        box = " ".join(f"{_num(lo[a])} {_num(hi[a])}" for a in range(3))
        lines.append(f"region {name} prism {box} {_num(xy)} {_num(xz)} {_num(yz)} side out units box")
        lines.append(f"fix {name} free wall/gran/region {law} region {name}")
    if not scene.planes and not scene.segments:
        lines.append("# (no walls)")
    return "\n".join(lines) + "\n"


def _data_text(scene: Scene, lo, hi) -> str:
    """read_data file: atom style sphere, `id type diameter density x y z`, then `id vx vy vz wx wy wz`."""
    p = scene.particles
    rho = scene.material.density
    out = [f"granval particles of {scene.source}", "", f"{p.count} atoms", "2 atom types", ""]
    for a, name in enumerate("xyz"):
        out.append(f"{_num(lo[a])} {_num(hi[a])} {name}lo {name}hi")
    out += ["", "Atoms # sphere", ""]
    for i in range(p.count):
        t = FROZEN_TYPE if p.fixed[i] else FREE_TYPE
        x = p.position[i]
        out.append(f"{i + 1} {t} {_num(2.0 * p.radius[i])} {_num(rho)} {_num(x[0])} {_num(x[1])} {_num(x[2])}")
    out += ["", "Velocities", ""]
    for i in range(p.count):
        v = np.zeros(3) if p.fixed[i] else p.velocity[i]
        w = np.zeros(3) if p.fixed[i] else p.angular_velocity[i]
        out.append(f"{i + 1} " + " ".join(_num(c) for c in (*v, *w)))
    return "\n".join(out) + "\n"


def render_scene(scene: Scene, folder, *, thermo_every: int | None = None,
                 segment_frames: int | None = None, ranks: int = 1) -> Rendered:
    """Write the deck, params.in, walls.in and particles.data for `scene` into `folder`, for `ranks` MPI ranks."""
    if scene.contact.tangential == "staticcap":  # refused before anything is written
        raise LammpsError(f"{scene.source}: [contact] tangential = \"staticcap\" (Eq. 16 capped at sticking, "
                          f"not the paper's discrete model) has no LAMMPS law: use \"static\" or \"history\", or "
                          "--engine numba")
    if scene.sink is not None:  # the Numba engine's alone (solver/sink.py): refused, never run without it
        raise LammpsError(f"{scene.source}: [sink] below_y = {scene.sink.below_y!r} (free beads below it leave "
                          f"the run) is the Numba engine's alone, the LAMMPS deck has none: remove [sink], or "
                          "--engine numba")
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    ts = time_step(scene)
    gamman, gammat = lammps_gammas(scene)
    style, mu = _pair_style(scene)
    lo, hi, styles = deck_domain(scene)
    grid = ("*", "*", "*") if ranks == 1 else processor_grid(scene.particles.position, lo, hi, ranks)
    differences = model_differences(scene)
    thickness = PLATE_THICKNESS * float(scene.particles.radius.min())
    walls = _walls_text(scene, thickness, [style == "p" for style in styles])
    g = float(np.linalg.norm(scene.gravity))
    if thermo_every is None:
        thermo_every = ts.steps_per_frame * max(1, ts.frames // 100)
    segment_frames = min(ts.frames, segment_frames or ts.frames)
    segment_steps = segment_frames * ts.steps_per_frame
    params = {
        "data_file": "particles.data", "walls_file": "walls.in", "dump_file": DUMP_FILE,
        "procs_x": str(grid[0]), "procs_y": str(grid[1]), "procs_z": str(grid[2]),
        "boundary_x": styles[0], "boundary_y": styles[1], "boundary_z": styles[2],
        "skin": _num(scene.skin * 2.0 * float(scene.particles.radius.max())),
        "pair_style": style, "pair_style_wall": style.replace("gran/", ""),
        "k_n": _num(scene.contact.normal_stiffness), "k_t": _num(scene.contact.tangential_stiffness),
        "gamman_pp": _num(gamman[0]), "gamman_pw": _num(gamman[1]),
        "gamman_wall": _num(gamman[1] if gamman[1] > 0.0 else WALL_GAMMAN_FLOOR),
        "gammat_pp": _num(gammat[0]), "gammat_pw": _num(gammat[1]), "mu": _num(mu),
        "dt": _num(ts.dt), "steps": str(ts.total_steps), "steps_per_frame": str(ts.steps_per_frame),
        "thermo_every": str(thermo_every),
        "segment_steps": str(segment_steps), "n_segments": str(-(-ts.total_steps // segment_steps)),
        "first_segment": "1", "resume": "0", "restart_file": "none",
        "n_frozen": str(int(scene.particles.fixed.sum())),
        "gravity": _num(g),
        "gravity_x": _num(scene.gravity[0] / g if g else 0.0), "gravity_y": _num(scene.gravity[1] / g if g else 0.0),
        "gravity_z": _num(scene.gravity[2] / g if g else 0.0),
        "drag": "1" if scene.drag is not None else "0",
    }
    if scene.drag is not None:
        d = scene.drag
        for a, name in enumerate("xyz"):
            params[f"drag_{name}lo"], params[f"drag_{name}hi"] = _num(d.lo[a]), _num(d.hi[a])
        params["drag_g_over_vt2"] = _num(g / d.terminal_velocity ** 2)
    header = [f"# granval parameters for {scene.source}: {scene.particles.count} particles, "
              f"variant {scene.contact.variant}, tangential {scene.contact.tangential}",
              f"# dt = tau/N lowered to fit the output interval (tau = {ts.collision_time!r} s); "
              f"{ts.frames} frames of {ts.steps_per_frame} steps",
              "# gamman/gammat in 1/s: _pp = free-free pairs, _pw = free-frozen pairs and walls "
              "(m_eff = the free mass)"]
    if differences:
        header.append("# MODEL DIFFERENCES (LAMMPS cannot express the scene exactly):")
        header += [f"#   - {line}" for line in differences]
    body = [f"variable {key} index {value}" for key, value in params.items()]
    (folder / "params.in").write_text("\n".join(header + [""] + body) + "\n")
    (folder / "walls.in").write_text(walls)
    (folder / "particles.data").write_text(_data_text(scene, lo, hi))
    deck_text = resources.files("granval.lammps_inputs").joinpath(DECK).read_text()
    if differences:
        note = ["# MODEL DIFFERENCES for this scene (see also params.in):"]
        note += [f"#   - {line}" for line in differences]
        deck_text = "\n".join(note) + "\n#\n" + deck_text
    (folder / DECK).write_text(deck_text)
    return Rendered(folder=folder, deck=DECK, steps=ts.total_steps, steps_per_frame=ts.steps_per_frame, dt=ts.dt,
                    pair_style=style, model_differences=tuple(differences), segment_steps=segment_steps,
                    processors=grid)
