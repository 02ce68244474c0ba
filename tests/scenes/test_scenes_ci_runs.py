"""The ci presets of every paper scene, settled once and run from the same bed in both engines.

Checks: the bed is at rest before the slit opens, no particle leaks through a wall or plate, the particle count is
conserved through recycling, and particles really leave through the slit (and recycle where the box is periodic).
"""
from pathlib import Path

import numpy as np
import pytest

from granval.comparison.flow import mass_flow_rate
from granval.liggghts_inputs.runner import run_liggghts
from granval.protocol import bed_attrs, prepare
from granval.scene import load_scene
from granval.solver.engine import run_scene
from granval.trajectory import read_trajectory

SCENES = Path(__file__).parents[2] / "scenes"
NAMES = ["channel_smooth", "channel_rough", "hopper_drain", "curtain"]


@pytest.fixture(scope="session")
def ci_runs(tmp_path_factory):
    """(scene, settle info, {engine: trajectory}) per scene, computed lazily and once per session."""
    folder = tmp_path_factory.mktemp("ci_runs")
    cache = {}

    def get(name, engine):
        if name not in cache:
            scene = load_scene(SCENES / f"{name}.toml", "ci")
            opened, info = prepare(scene, folder / "states", log=lambda *_: None)
            cache[name] = (scene, opened, info, {})
        scene, opened, info, runs = cache[name]
        if engine not in runs:
            out = folder / f"{name}.{engine}.h5"
            if engine == "numba":
                run_scene(opened, out, progress=False, attrs=bed_attrs(info))
            else:
                run_liggghts(opened, out, progress=False, attrs=bed_attrs(info))
            runs[engine] = read_trajectory(out)
        return scene, info, runs[engine]
    return get


def leaks(scene, traj):
    """Free particles found behind a side wall or the glass, or having crossed a hopper plate between two frames.

    The space under the plates is reachable from below (a drained bead can bounce up into it), so a plate leak is a
    change of side while the bead lies over the plate's face in both frames.
    """
    free = ~traj.fixed
    pos = traj.position[:, free]
    r = traj.radius[free]
    tol = 0.5 * r  # a contact overlaps by a small fraction of R; half a radius is a leak
    bad = np.abs(pos[..., 0]) + r - tol > scene.hopper.half_width
    if not scene.box or not scene.box.periodic[2]:
        depth = scene.planes[3].point[2]
        bad |= (pos[..., 2] - r + tol < 0) | (pos[..., 2] + r - tol > depth)
    count = int(bad.sum())
    for plate in scene.segments:
        normal = np.cross(plate.edge1, plate.edge2)
        normal /= np.linalg.norm(normal)
        rel = pos - plate.corner
        side = np.sign(rel @ normal)
        a = rel @ plate.edge1 / (plate.edge1 @ plate.edge1)
        b = rel @ plate.edge2 / (plate.edge2 @ plate.edge2)
        over = (a > 0) & (a < 1) & (b > 0) & (b < 1)
        count += int(((side[1:] != side[:-1]) & over[1:] & over[:-1]).sum())
    return count


@pytest.mark.parametrize("name", NAMES)
def test_settled_bed_is_at_rest_before_opening(ci_runs, name):
    scene, info, _ = ci_runs(name, "numba")
    assert info["settled_at_rest"], info
    assert info["settled_max_speed"] < scene.settle.rest_speed
    assert info["settled_time"] < scene.settle.duration   # at rest before the cap, not stopped by it


@pytest.mark.parametrize("engine", ["numba", "liggghts"])
@pytest.mark.parametrize("name", NAMES)
def test_ci_preset_runs_without_leaks_and_conserves_particles(request, ci_runs, name, engine):
    if engine == "liggghts":
        request.getfixturevalue("liggghts")
    scene, info, traj = ci_runs(name, engine)
    n = scene.particles.count
    # the run records the bed it started from (at rest, its fastest speed) and its warm run time
    assert traj.attrs["settled_at_rest"] and traj.attrs["settled_max_speed"] == info["settled_max_speed"]
    assert not traj.attrs["allow_moving_bed"]
    assert traj.attrs["run_seconds"] > 0 and traj.attrs["compile_seconds"] >= 0
    assert traj.position.shape[1] == n and np.isfinite(traj.position).all()
    assert leaks(scene, traj) == 0
    if scene.box is not None:
        lo, hi = scene.box.lo, scene.box.hi
        for axis in np.flatnonzero(scene.box.periodic):
            assert (traj.position[:, :, axis] >= lo[axis]).all() and (traj.position[:, :, axis] < hi[axis]).all()
    flow = mass_flow_rate(traj, scene.hopper.y)
    assert flow.crossings > 20  # the slit is open and particles pass it
    if scene.box is not None and scene.box.periodic[1]:
        assert (traj.image[-1, :, 1] != 0).sum() > 20  # and recycle through the periodic y axis
    else:
        below = traj.position[-1, ~traj.fixed, 1] < scene.hopper.y
        assert below.sum() > 0.1 * n  # drained into the bin


@pytest.mark.parametrize("name", ["channel_smooth", "hopper_drain"])
def test_both_engines_start_from_the_same_bed(ci_runs, liggghts, name):
    _, _, numba = ci_runs(name, "numba")
    _, _, lig = ci_runs(name, "liggghts")
    np.testing.assert_array_equal(numba.position[0], lig.position[0])
    np.testing.assert_array_equal(numba.radius, lig.radius)
