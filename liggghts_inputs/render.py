"""Render a scene into a folder that LIGGGHTS runs with plain `liggghts -in explicit.in` from inside it.

The deck (explicit.in, package data) is generic; the scene goes into params.in (index variables), walls.in
(wall/gran fixes), particles.data (read_data with Atoms + Velocities) and one ASCII STL per plane segment.
Numbers are written with repr(), i.e. the shortest text that reads back to the same double.
"""
from __future__ import annotations

from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from granval.scene import Scene, SceneError
from granval.solver.parameters import STATIC_GAMMAT, liggghts_gammas, time_step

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


def _domain(scene: Scene) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """Box bounds and boundary styles: periodic axes from [box]; others shrink-wrapped ('m') around everything."""
    p = scene.particles
    pts = [p.position - p.radius[:, None], p.position + p.radius[:, None]]
    pts += [pl.point[None, :] for pl in scene.planes]
    for s in scene.segments:
        pts.append(np.array([s.corner, s.corner + s.edge1, s.corner + s.edge2, s.corner + s.edge1 + s.edge2]))
    if scene.box is not None:
        pts += [scene.box.lo[None, :], scene.box.hi[None, :]]
    pts = np.concatenate(pts)
    margin = 4.0 * float(p.radius.max())
    lo, hi = pts.min(axis=0) - margin, pts.max(axis=0) + margin
    styles = ["m", "m", "m"]
    if scene.box is not None:
        for a in range(3):
            if scene.box.periodic[a]:
                lo[a], hi[a], styles[a] = scene.box.lo[a], scene.box.hi[a], "p"
    return lo, hi, styles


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
        stls.append((f"{name}.stl", _stl(name, seg)))
        lines.append(f"fix {name} all mesh/surface file {name}.stl type {WALL_TYPE}")
    if scene.segments:
        names = " ".join(f"segment_{k + 1}" for k in range(len(scene.segments)))
        lines.append(f"fix segments all wall/gran {model} mesh n_meshes {len(scene.segments)} meshes {names}")
    if not scene.planes and not scene.segments:
        lines.append("# (no walls)")
    return "\n".join(lines) + "\n", stls


def _stl(name: str, seg) -> str:
    """A parallelogram as two triangles split along the diagonal corner -> corner + edge1 + edge2."""
    c, e1, e2 = seg.corner, seg.edge1, seg.edge2
    normal = np.cross(e1, e2)
    normal = normal / np.linalg.norm(normal)
    out = [f"solid {name}"]
    for tri in ((c, c + e1, c + e1 + e2), (c, c + e1 + e2, c + e2)):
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


def render_scene(scene: Scene, folder, *, thermo_every: int | None = None) -> Rendered:
    """Write the deck, params.in, walls.in, particles.data and STL files for `scene` into `folder`."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    ts = time_step(scene)
    gamman, gammat = liggghts_gammas(scene)
    tangential, mu = _liggghts_tangential(scene)
    if scene.contact.tangential == "static":
        gammat = np.array([STATIC_GAMMAT, STATIC_GAMMAT])
    lo, hi, styles = _domain(scene)
    differences = model_differences(scene)
    walls, stls = _walls_text(scene)
    g = float(np.linalg.norm(scene.gravity))
    if thermo_every is None:
        thermo_every = ts.steps_per_frame * max(1, ts.frames // 100)

    params = {
        "data_file": "particles.data", "walls_file": "walls.in", "dump_file": DUMP_FILE,
        "boundary_x": styles[0], "boundary_y": styles[1], "boundary_z": styles[2],
        "skin": _num(scene.skin * 2.0 * float(scene.particles.radius.max())),
        "k_n": _num(scene.contact.normal_stiffness), "k_t": _num(scene.contact.tangential_stiffness),
        "gamman_pp": _num(gamman[0]), "gamman_pw": _num(gamman[1]),
        "gammat_pp": _num(gammat[0]), "gammat_pw": _num(gammat[1]),
        "mu": _num(mu), "tangential": tangential,
        "dt": _num(ts.dt), "steps": str(ts.total_steps), "steps_per_frame": str(ts.steps_per_frame),
        "thermo_every": str(thermo_every),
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
                    tangential=tangential, model_differences=tuple(differences))
