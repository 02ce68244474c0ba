"""Render a scene into a folder that LIGGGHTS runs with plain `liggghts -in explicit.in` from inside it.

The deck (explicit.in, package data) is generic; the scene goes into params.in (index variables), walls.in
(wall/gran fixes), particles.data (read_data with Atoms + Velocities) and one ASCII STL per plane segment.
Numbers are written with repr(), i.e. the shortest text that reads back to the same double.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from granval.external import deck_domain
from granval.physics import STATIC_GAMMAT, liggghts_gammas, time_step
from granval.scene import Scene, SceneError

DECK = "explicit.in"
DUMP_FILE = "frames.dump"
FREE_TYPE, WALL_TYPE = 1, 2


class LiggghtsError(SceneError):
    """LIGGGHTS is missing, cannot express the scene, or failed; the message says which and why."""


@dataclass(frozen=True)
class Rendered:
    folder: Path
    deck: str
    steps: int
    steps_per_frame: int
    dt: float
    tangential: str                   # the LIGGGHTS tangential model name
    model_differences: tuple[str, ...]
    segment_steps: int = 0            # a restart file after every segment (explicit.in)
    processors: tuple = ("*", "*", "*")   # the `processors` grid Px Py Pz (`*`: LIGGGHTS chooses; one rank)


def _num(x) -> str:
    return repr(float(x))


def model_differences(scene: Scene) -> list[str]:
    """What LIGGGHTS computes differently from the scene as written (empty for variant "liggghts", verlet)."""
    notes = []
    c = scene.contact
    if c.variant == "paper":
        notes.append('variant "paper" is run with LIGGGHTS hooke/stiffness laws: normal damping m_eff*gamman with '
                     'gamman from the mean particle (not Eq. 10 per pair), lever arms R - d/2 (not R), and '
                     "dashpots that see Verlet's half-step velocity (not a predicted full-step one)")
        if c.tangential == "history":
            notes.append('LIGGGHTS projects the history spring onto the tangent plane (the paper rotates it, keeping '
                         'its length) and caps only the spring at mu|F_n| (the paper: spring + dashpot); eta_t is '
                         'mapped to gammat = eta_t/m_eff of the mean particle')
        if c.tangential == "static":
            notes.append(f'static friction is no_history with gammat = {STATIC_GAMMAT:g}: '
                         'F_t = -min(m_eff gammat |v_t|, mu |F_n|) t')
    if scene.time.integrator == "rk2":
        notes.append('integrator "rk2" is not available in LIGGGHTS: run with velocity Verlet (fix nve/sphere)')
    return notes


def _liggghts_tangential(scene: Scene) -> tuple[str, float]:
    """(tangential model, friction): mu = 0 or "none" becomes no_history with mu = 0, exactly zero F_t."""
    mu = scene.material.friction
    if scene.contact.tangential == "none" or mu == 0.0:
        return "no_history", 0.0
    if scene.contact.tangential == "static":
        return "no_history", mu
    return "history", mu


# A grid whose busiest rank holds within this fraction of the best grid's busiest rank counts as balanced: among
# those, the one with the least cut area (the ghost layers the ranks exchange every step) is taken.
BALANCE_SLACK = 0.05


def rank_counts(position: np.ndarray, lo, hi, grid) -> np.ndarray:
    """Particles per rank of LIGGGHTS' uniform processors grid (Px, Py, Pz) over the box [lo, hi]: each axis cut
    into equal slabs, a particle owned by the sub-box its centre is in."""
    lo, hi, grid = np.asarray(lo, float), np.asarray(hi, float), np.asarray(grid, int)
    cell = np.floor((position - lo) / (hi - lo) * grid).astype(np.int64)
    cell = np.clip(cell, 0, grid - 1)
    flat = (cell[:, 0] * grid[1] + cell[:, 1]) * grid[2] + cell[:, 2]
    return np.bincount(flat, minlength=int(np.prod(grid)))


def processor_grid(position: np.ndarray, lo, hi, ranks: int) -> tuple[int, int, int]:
    """The `processors` grid a LIGGGHTS user would pick for `ranks` ranks: the one that balances the particles.

    Rule: of all grids Px Py Pz = ranks, those whose busiest rank holds at most (1 + BALANCE_SLACK) times the
    particles of the best grid's busiest rank (counted from the initial positions, `rank_counts`), and among them
    the one with the least cut area. LIGGGHTS' own default minimises the cut area of the box alone, so a tall
    periodic channel whose bed fills its lower part is cut across y, and one rank gets nearly every bead.
    """
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    length = hi - lo
    grids = [(px, py, ranks // (px * py)) for px in range(1, ranks + 1) if ranks % px == 0
             for py in range(1, ranks // px + 1) if (ranks // px) % py == 0]
    busiest = {g: int(rank_counts(position, lo, hi, g).max()) for g in grids}
    best = min(busiest.values())
    balanced = [g for g in grids if busiest[g] <= (1.0 + BALANCE_SLACK) * best]
    area = lambda g: sum((g[a] - 1) * length[(a + 1) % 3] * length[(a + 2) % 3] for a in range(3))
    return min(balanced, key=lambda g: (area(g), g))


def _walls_text(scene: Scene) -> tuple[str, list[tuple[str, str]]]:
    """walls.in and the STL files: axis-aligned planes as primitives, segments as meshes."""
    lines = ["# walls of the scene, rendered by granval; model and properties as the particle pairs (type 2)", ""]
    stls = []
    model = "model hooke/stiffness tangential ${tangential}"
    for k, plane in enumerate(scene.planes):
        axis = np.flatnonzero(np.abs(plane.normal) > 0.0)
        if len(axis) != 1:
            raise LiggghtsError(f"[[walls.plane]] #{k + 1}: normal {plane.normal.tolist()} is not along x, y or z; "
                                "LIGGGHTS primitive walls are axis-aligned only. Use an axis-aligned plane or a "
                                "[[walls.segment]] (rendered as an STL mesh) instead")
        a = int(axis[0])
        lines.append(f"fix plane_{k + 1} all wall/gran {model} primitive type {WALL_TYPE} "
                     f"{'xyz'[a]}plane {_num(plane.point[a])}")
    for k, seg in enumerate(scene.segments):
        name = f"segment_{k + 1}"
        stls.append((f"{name}.stl", _stl(name, seg, *_tiling(scene, seg, f"[[walls.segment]] #{k + 1}"))))
        lines.append(f"fix {name} all mesh/surface file {name}.stl type {WALL_TYPE}")
    if scene.segments:
        names = " ".join(f"segment_{k + 1}" for k in range(len(scene.segments)))
        lines.append(f"fix segments all wall/gran {model} mesh n_meshes {len(scene.segments)} meshes {names}")
    if not scene.planes and not scene.segments:
        lines.append("# (no walls)")
    return "\n".join(lines) + "\n", stls


def _tile_nodes(seg, n1: int, n2: int):
    """Node (i, j) of the n1 x n2 tiling of a segment: corner + edge1 i/n1 + edge2 j/n2 (edges end exactly)."""
    c, e1, e2 = seg.corner, seg.edge1, seg.edge2
    return lambda i, j: c + e1 * (i / n1) + e2 * (j / n2)


def _triangles(seg, n1: int, n2: int):
    """The tiling's triangles: each cell split along its diagonal node (i, j) -> node (i + 1, j + 1)."""
    node = _tile_nodes(seg, n1, n2)
    for i in range(n1):
        for j in range(n2):
            yield node(i, j), node(i + 1, j), node(i + 1, j + 1)
            yield node(i, j), node(i + 1, j + 1), node(i, j + 1)


def _fits_periodic_box(scene: Scene, tris: np.ndarray) -> bool:
    """Whether LIGGGHTS 3.8 can build the topology of a mesh of these triangles (n, 3, 3) in the scene's box.

    Where a periodic axis is short next to the triangles, LIGGGHTS aborts at the setup of the run with
    `ERROR on proc 0: assertion failed (./src/region_neighbor_list_I.h:165)` (the curtain: plates 2 mm long in a
    0.69 mm periodic depth). Its mesh topology (SurfaceMesh::buildNeighbours) bins the element centres, ghost
    images included, on a grid over the box with bins of about 4 rBound (rBound: the largest centre-to-node
    distance; one bin if the axis is shorter), widened by one bin on each side, and looks at the 27 bins around
    each element. A mesh element gets a periodic image when its centre lies within rBound + cutneighmax/2 of a face;
    when that reach exceeds the box length, images can be imaged again (2L away). An image centre
    more than one bin past the box indexes past the grid. So every periodic axis the mesh reaches needs
    rBound + cutneighmax/2 < bin size (<= the box length). Checked here with the whole cutneighmax (2 R_max + skin)
    as a margin. Each segment is its own mesh, with its own rBound.
    """
    if scene.box is None or not any(scene.box.periodic):
        return True
    centre = tris.mean(axis=1)
    r_bound = np.linalg.norm(tris - centre[:, None, :], axis=2).max(axis=1)
    r_max = float(r_bound.max())
    cut = 2.0 * float(scene.particles.radius.max()) * (1.0 + scene.skin)  # 2 R_max + skin
    for a in np.flatnonzero(scene.box.periodic):
        lo, hi = float(scene.box.lo[a]), float(scene.box.hi[a])
        reach = r_bound + cut
        if not ((centre[:, a] - lo < reach) | (hi - centre[:, a] < reach)).any():
            continue  # no element gets an image across this axis
        length = hi - lo
        bins = max(1, int((length + 4.0 * r_max * 1e-10) / (4.0 * r_max)))
        if r_max + cut >= length / bins:
            return False
    return True


def _tiling(scene: Scene, seg, where: str) -> tuple[int, int]:
    """(n1, n2): the coarsest tiling of a segment into n1 x n2 cells (2 triangles each) that LIGGGHTS can load.

    One cell (two triangles) wherever that works, as it always did; a segment that reaches across a short periodic
    axis is cut into smaller triangles (see _fits_periodic_box). The tiles cover exactly the same parallelogram, so
    both engines still see the same plate: the Numba engine keeps the scene's one segment, LIGGGHTS gets coplanar
    triangles whose shared edges it marks inactive (no edge contacts inside a flat plate).
    """
    l1, l2 = float(np.linalg.norm(seg.edge1)), float(np.linalg.norm(seg.edge2))
    longest = max(l1, l2)
    tried = set()
    for m in range(1, 2001):
        n1 = max(1, math.ceil(l1 * m / longest - 1e-9))
        n2 = max(1, math.ceil(l2 * m / longest - 1e-9))
        if (n1, n2) in tried:
            continue
        tried.add((n1, n2))
        if n1 * n2 > 100_000:
            break
        if _fits_periodic_box(scene, np.array(list(_triangles(seg, n1, n2)))):
            return n1, n2
    raise LiggghtsError(f"{where}: no triangulation of this segment fits LIGGGHTS 3.8's mesh bins in the periodic "
                        "box (its triangles must be smaller than the periodic length minus the neighbour cut-off, "
                        "but not much smaller than the cut-off); make the periodic box longer")


def _stl(name: str, seg, n1: int = 1, n2: int = 1) -> str:
    """A parallelogram as n1 x n2 cells of two triangles each (see _triangles), all with the segment's normal."""
    normal = np.cross(seg.edge1, seg.edge2)
    normal = normal / np.linalg.norm(normal)
    out = [f"solid {name}"]
    for tri in _triangles(seg, n1, n2):
        out.append("  facet normal " + " ".join(_num(v) for v in normal))
        out.append("    outer loop")
        for vertex in tri:
            out.append("      vertex " + " ".join(_num(v) for v in vertex))
        out.append("    endloop")
        out.append("  endfacet")
    out.append(f"endsolid {name}")
    return "\n".join(out) + "\n"


def _data_text(scene: Scene, lo, hi) -> str:
    """read_data file: atom style sphere, `id type diameter density x y z`, then `id vx vy vz wx wy wz`."""
    p = scene.particles
    rho = scene.material.density
    out = [f"granval particles of {scene.source}", "",
           f"{p.count} atoms", "2 atom types", ""]
    for a, name in enumerate("xyz"):
        out.append(f"{_num(lo[a])} {_num(hi[a])} {name}lo {name}hi")
    out += ["", "Atoms", ""]
    for i in range(p.count):
        t = WALL_TYPE if p.fixed[i] else FREE_TYPE
        x = p.position[i]
        out.append(f"{i + 1} {t} {_num(2.0 * p.radius[i])} {_num(rho)} {_num(x[0])} {_num(x[1])} {_num(x[2])}")
    out += ["", "Velocities", ""]
    for i in range(p.count):
        # fixed particles stand still and do not spin (as in the Numba engine)
        v = np.zeros(3) if p.fixed[i] else p.velocity[i]
        w = np.zeros(3) if p.fixed[i] else p.angular_velocity[i]
        out.append(f"{i + 1} " + " ".join(_num(c) for c in (*v, *w)))
    return "\n".join(out) + "\n"


def render_scene(scene: Scene, folder, *, thermo_every: int | None = None,
                 segment_frames: int | None = None, ranks: int = 1) -> Rendered:
    """Write the deck, params.in, walls.in, particles.data and STL files for `scene` into `folder`, for a run on
    `ranks` MPI ranks (the `processors` grid: `processor_grid`; on one rank `* * *`, LIGGGHTS' own choice)."""
    if scene.contact.tangential == "staticcap":  # refused before anything is written
        raise LiggghtsError(f"{scene.source}: [contact] tangential = \"staticcap\" (Eq. 16 capped at sticking, "
                            f"not the paper's discrete model) has no LIGGGHTS law: use \"static\" or \"history\", or "
                            "--engine numba")
    if scene.sink is not None:  # the Numba engine's alone (solver/sink.py): refused, never run without it
        raise LiggghtsError(f"{scene.source}: [sink] below_y = {scene.sink.below_y!r} (free beads below it leave "
                            f"the run) is the Numba engine's alone, the LIGGGHTS deck has none: remove [sink], or "
                            "--engine numba")
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    ts = time_step(scene)
    gamman, gammat = liggghts_gammas(scene)
    tangential, mu = _liggghts_tangential(scene)
    if scene.contact.tangential == "static":
        gammat = np.array([STATIC_GAMMAT, STATIC_GAMMAT])
    lo, hi, styles = deck_domain(scene)
    grid = ("*", "*", "*") if ranks == 1 else processor_grid(scene.particles.position, lo, hi, ranks)
    differences = model_differences(scene)
    walls, stls = _walls_text(scene)
    g = float(np.linalg.norm(scene.gravity))
    if thermo_every is None:
        thermo_every = ts.steps_per_frame * max(1, ts.frames // 100)
    # a restart file every segment_frames frames (the runner's checkpoint cadence); by default one segment
    segment_frames = min(ts.frames, segment_frames or ts.frames)
    segment_steps = segment_frames * ts.steps_per_frame

    params = {
        "data_file": "particles.data", "walls_file": "walls.in", "dump_file": DUMP_FILE,
        "procs_x": str(grid[0]), "procs_y": str(grid[1]), "procs_z": str(grid[2]),
        "boundary_x": styles[0], "boundary_y": styles[1], "boundary_z": styles[2],
        "skin": _num(scene.skin * 2.0 * float(scene.particles.radius.max())),
        "k_n": _num(scene.contact.normal_stiffness), "k_t": _num(scene.contact.tangential_stiffness),
        "gamman_pp": _num(gamman[0]), "gamman_pw": _num(gamman[1]),
        "gammat_pp": _num(gammat[0]), "gammat_pw": _num(gammat[1]),
        "mu": _num(mu), "tangential": tangential,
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
              "# gamman/gammat in 1/s per type pair: _pp = (1,1) free-free, _pw = (1,2) free-wall/frozen"]
    if ranks > 1:
        counts = rank_counts(scene.particles.position, lo, hi, grid)
        header.append(f"# processors {grid[0]} {grid[1]} {grid[2]} for {ranks} ranks: particles per rank "
                      f"{counts.min()}-{counts.max()} (the grid that balances them; other rank counts: "
                      "-var procs_x '*' -var procs_y '*' -var procs_z '*')")
    if differences:
        header.append("# MODEL DIFFERENCES (LIGGGHTS cannot express the scene exactly):")
        header += [f"#   - {line}" for line in differences]
    body = [f"variable {key} index {value}" for key, value in params.items()]
    (folder / "params.in").write_text("\n".join(header + [""] + body) + "\n")
    (folder / "walls.in").write_text(walls)
    for name, text in stls:
        (folder / name).write_text(text)
    (folder / "particles.data").write_text(_data_text(scene, lo, hi))

    deck_text = resources.files("granval.liggghts_inputs").joinpath(DECK).read_text()
    if differences:
        note = ["# MODEL DIFFERENCES for this scene (see also params.in):"]
        note += [f"#   - {line}" for line in differences]
        deck_text = "\n".join(note) + "\n#\n" + deck_text
    (folder / DECK).write_text(deck_text)
    return Rendered(folder=folder, deck=DECK, steps=ts.total_steps, steps_per_frame=ts.steps_per_frame, dt=ts.dt,
                    tangential=tangential, model_differences=tuple(differences), segment_steps=segment_steps,
                    processors=grid)
