"""A bed cut from another scene's settled bed (Section 2.4's bed, reused at a lower height).

A scene whose [settle] names `cut_from` (the parent) takes the parent's settled bed, keeps its free beads whose
centre lies below `cut_below_y`, adds its own fixed beads (by its own rules: they are walls, and must be the
parent's wherever the kept beads can reach them) and settles that with its own slit closed until at rest
(`settling.settle`, from the cut): the beads just below the cut carried the removed ones' weight, and their
release moves the top faster than the rest test allows (docs/usage.md). The cut is valid only where the kept beads
would have settled so in this scene: the same beads, material and contact, the same walls, fixed beads and
periodic bounds within a bead's reach of them, a height above the closed slit and below the parent's surface; this
scene's box must hold every kept bead. Anything else is refused in one line naming cut_from or cut_below_y.
"""
from __future__ import annotations

import numpy as np

from granval.overrides import settling_scene, with_replica
from granval.scene import Scene, SceneError, cut_source, load_scene, parse_sections

# the parent bed's surface, for the cut's upper bound: this quantile of its free beads' tops (y + r). A simple
# measure (comparison/surface.py's half-fraction surface is a floor higher up): above nearly every bead, below the
# few that rest on the heap's top alone
SURFACE_QUANTILE = 0.99

_PARENTS: dict = {}


def parent_of(scene: Scene) -> Scene:
    """The scene `cut_from` names at `cut_preset`, as the replica the scene is (its [sample] seed shifted alike)."""
    s = scene.settle
    path = cut_source(scene)
    if not path.is_file():
        _refuse(scene, "cut_from", s.cut_from, f"a scene file (there is none at {path})")
    replica = int(dict(scene.overrides).get("replica", 1))
    text = path.read_text()
    memo = (str(path.resolve()), text, s.cut_preset, replica)
    if memo not in _PARENTS:
        parent = with_replica(load_scene(path, s.cut_preset), replica)
        if parent.settle is None or parent.settle.cut_from is not None:
            _refuse(scene, "cut_from", s.cut_from, "a scene that settles its own bed (a [settle] stage without "
                    "cut_from)")
        _PARENTS.clear()                    # one parent at a time: its particles are the bulk of it
        _PARENTS[memo] = parent
    return _PARENTS[memo]


def surface(state: dict) -> float:
    """The bed's top: the SURFACE_QUANTILE quantile of its free beads' tops (m)."""
    free = ~state["fixed"]
    return float(np.quantile(state["position"][free, 1] + state["radius"][free], SURFACE_QUANTILE))


def kept(state: dict, below_y: float) -> np.ndarray:
    """Which beads of a settled `state` a cut at `below_y` keeps: the free ones whose centre lies below it."""
    return ~state["fixed"] & (state["position"][:, 1] < below_y)


def cut_bed(scene: Scene, parent: Scene, state: dict) -> dict:
    """The parent's settled `state` cut for `scene`: its free beads below cut_below_y (their velocities and spins as
    they were), then the scene's own fixed beads; checked (`check_cut`). A bed dict as settling.settle takes it."""
    s = scene.settle
    top = surface(state)
    if not s.floor_y < s.cut_below_y < top:
        _refuse(scene, "cut_below_y", s.cut_below_y, f"a height in ({s.floor_y:g}, {top:.6g}) m: above the closed "
                f"slit ([settle] floor_y) and below the surface of {s.cut_from}'s bed (the "
                f"{SURFACE_QUANTILE:g} quantile of its beads' tops)")
    keep = kept(state, s.cut_below_y)
    check_cut(scene, parent, state["position"][keep], state["radius"][keep])
    p = scene.particles
    own = p.fixed
    return dict(position=np.concatenate([state["position"][keep], p.position[own]]),
                velocity=np.concatenate([state["velocity"][keep], np.zeros((int(own.sum()), 3))]),
                angular_velocity=np.concatenate([state["angular_velocity"][keep], np.zeros((int(own.sum()), 3))]),
                radius=np.concatenate([state["radius"][keep], p.radius[own]]),
                fixed=np.concatenate([np.zeros(int(keep.sum()), bool), np.ones(int(own.sum()), bool)]))


def check_cut(scene: Scene, parent: Scene, x: np.ndarray, r: np.ndarray):
    """Refuse (SceneError, one line) a cut whose kept beads (centres x, radii r) would not have settled so in
    `scene`: other beads, material or contact, other walls, fixed beads or periodic bounds within reach of them, or
    a box that does not hold them."""
    if len(r) == 0:
        _refuse(scene, "cut_below_y", scene.settle.cut_below_y, "a height with beads of the bed below it")
    why = _differences(scene, parent, x, r)
    if why:
        _refuse(scene, "cut_from", scene.settle.cut_from, f"a scene whose bed settles as this one's would: {why}")
    box = scene.box
    if box is not None:
        above = np.where(box.periodic, x >= box.hi, x > box.hi)
        outside = (x < box.lo).any(axis=1) | above.any(axis=1)
        if outside.any():
            k = int(np.argmax(outside))
            _refuse(scene, "cut_below_y", scene.settle.cut_below_y, f"a cut whose beads this scene's [box] holds: "
                    f"a kept bead lies at {x[k].tolist()}, outside [box] {box.lo.tolist()} .. {box.hi.tolist()}")


def _differences(scene: Scene, parent: Scene, x: np.ndarray, r: np.ndarray) -> str:
    """What differs between the two scenes as the kept beads see them ('' if nothing)."""
    mine, theirs = (parse_sections(s.text, s.preset or None) for s in (scene, parent))
    for name, sections in (("this scene", mine), ("its", theirs)):
        if sections.sample is None or any(not row["fixed"] for row in sections.particles):
            return f"{name} free beads do not all come from one [sample]"
    sizes = ("mean_diameter", "std_fraction", "cutoff_sigma")
    if any(getattr(mine.sample, k) != getattr(theirs.sample, k) for k in sizes):
        return "other bead sizes ([sample] " + ", ".join(f"{k} {getattr(theirs.sample, k):g}" for k in sizes) + ")"
    a, b = settling_scene(scene), settling_scene(parent)
    if a.material != b.material:
        return f"another material as the bed settles ({b.material})"
    if a.contact != b.contact:
        return f"another contact as the bed settles ({b.contact})"
    if not np.array_equal(a.gravity, b.gravity):
        return f"another gravity ({b.gravity.tolist()})"
    reach = 2.0 * float(r.max())
    if _near_planes(a, x, r, reach) != _near_planes(b, x, r, reach):
        return "other plane walls (or settling floor) within a bead's reach of the kept beads"
    if _near_segments(a, x, r, reach) != _near_segments(b, x, r, reach):
        return "other segment walls (hopper plates) within a bead's reach of the kept beads"
    if _near_fixed(a, x, reach) != _near_fixed(b, x, reach):
        return "other fixed beads within a bead's reach of the kept beads"
    for axis in range(3):
        ends = [_axis(s, axis) for s in (a, b)]
        near = any(e[0] and (x[:, axis].min() - e[1] < reach or e[2] - x[:, axis].max() < reach) for e in ends)
        if near and ends[0] != ends[1]:
            return f"another periodic bound along {'xyz'[axis]} where the kept beads reach it"
    return ""


def _axis(scene: Scene, axis: int) -> tuple:
    """(periodic, lo, hi) of one axis of the box (not periodic: no bounds that beads meet across)."""
    box = scene.box
    if box is None or not box.periodic[axis]:
        return (False, 0.0, 0.0)
    return (True, float(box.lo[axis]), float(box.hi[axis]))


def _near_planes(scene: Scene, x, r, reach) -> set:
    """The planes (normal, offset) some kept bead is within `reach` of."""
    out = set()
    for plane in scene.planes:
        gap = (x - plane.point) @ plane.normal - r
        if gap.min() < reach:
            out.add((*np.round(plane.normal, 12).tolist(), round(float(plane.point @ plane.normal), 12)))
    return out


def _near_segments(scene: Scene, x, r, reach) -> set:
    """The parallelograms whose bounding box, widened by `reach` and a radius, holds a kept bead's centre."""
    out = set()
    for seg in scene.segments:
        corners = seg.corner + np.array([[0, 0], [1, 0], [0, 1], [1, 1]]) @ np.array([seg.edge1, seg.edge2])
        lo, hi = corners.min(axis=0) - reach - r.max(), corners.max(axis=0) + reach + r.max()
        if ((x >= lo) & (x <= hi)).all(axis=1).any():
            out.add(tuple(np.round(np.concatenate([seg.corner, seg.edge1, seg.edge2]), 12).tolist()))
    return out


def _near_fixed(scene: Scene, x, reach) -> set:
    """The fixed beads (centre, radius) within `reach` plus their radius of a kept bead's centre."""
    p = scene.particles
    fixed = np.flatnonzero(p.fixed)
    if len(fixed) == 0:
        return set()
    from scipy.spatial import cKDTree
    hits = cKDTree(x).query_ball_point(p.position[fixed], reach + p.radius[fixed])
    return {tuple(np.round(np.append(p.position[i], p.radius[i]), 12).tolist())
            for i, near in zip(fixed, hits) if near}


def _refuse(scene: Scene, key: str, value, allowed: str):
    raise SceneError(f"{scene.source}: [settle]: {key} = {value!r} is not allowed; expected {allowed}")
