"""The LIGGGHTS engine: rendering, running by hand and through the runner/CLI, errors, periodic box, drag."""
import shutil
import subprocess

import h5py
import numpy as np
import pytest

from granval import cli
from granval.liggghts_inputs import runner as runner_module
from granval.liggghts_inputs.render import LiggghtsError, render_scene
from granval.liggghts_inputs.runner import run_liggghts
from granval.scene import SceneError, parse_scene
from granval.solver.engine import run_scene
from granval.physics import time_step
from granval.trajectory import read_trajectory
from like_for_like import assert_like_for_like, run_both

BASE = """
[material]
density = 2500.0
restitution = 0.9
friction = 0.3
[contact]
normal_stiffness = 1.0e4
tangential = "history"
variant = "liggghts"
[time]
steps_per_collision = 50
duration = 2.0e-4
output_interval = 2.0e-5
"""

FLOOR = """
[gravity]
acceleration = [0.0, 0.0, -9.81]
[[walls.plane]]
point = [0.0, 0.0, 0.0]
normal = [0.0, 0.0, 1.0]
[[walls.segment]]
corner = [-0.01, -0.01, 0.01]
edge1 = [0.02, 0.0, 0.0]
edge2 = [0.0, 0.02, 0.0]
[[particles]]
position = [0.0, 0.0, 0.00205]
velocity = [0.3, 0.0, -0.5]
angular_velocity = [0.0, 20.0, 0.0]
radius = 0.002
[[particles]]
position = [0.005, 0.0, 0.0021]
radius = 0.002
fixed = true
"""

def test_rendered_folder_runs_by_hand(liggghts, tmp_path):
    scene = parse_scene(BASE + FLOOR)
    rendered = render_scene(scene, tmp_path)
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == ["explicit.in", "params.in", "particles.data", "segment_1.stl", "walls.in"]
    data = (tmp_path / "particles.data").read_text()
    assert "Velocities" in data and "2 atom types" in data
    assert (tmp_path / "segment_1.stl").read_text().count("facet normal") == 2
    walls = (tmp_path / "walls.in").read_text()
    assert "primitive type 2 zplane 0.0" in walls and "mesh n_meshes 1 meshes segment_1" in walls
    # exactly what a user types, from inside the folder
    done = subprocess.run(["liggghts", "-in", "explicit.in"], cwd=tmp_path, capture_output=True, text=True,
                          timeout=60)
    assert done.returncode == 0, done.stdout[-2000:]
    dump = (tmp_path / "frames.dump").read_text()
    assert dump.count("ITEM: TIMESTEP") == time_step(scene).frames + 1
    assert rendered.steps == time_step(scene).total_steps

def test_runner_writes_the_numba_layout(liggghts, tmp_path):
    scene = parse_scene(BASE + FLOOR)
    run_scene(scene, tmp_path / "numba.h5", progress=False, scene_path="floor.toml")
    meta = run_liggghts(scene, tmp_path / "liggghts.h5", progress=False, scene_path="floor.toml")
    assert {"steps", "wall_s", "particle_steps_per_s"} <= set(meta)
    assert meta["steps"] == time_step(scene).total_steps
    with h5py.File(tmp_path / "numba.h5") as fa, h5py.File(tmp_path / "liggghts.h5") as fb:
        names_a, names_b = [], []
        fa.visit(names_a.append)
        fb.visit(names_b.append)
        assert names_a == names_b
        keys_a = set(fa["parameters/granval"].attrs)
        keys_b = set(fb["parameters/granval"].attrs)
        assert keys_a <= keys_b
    a, b = read_trajectory(tmp_path / "numba.h5"), read_trajectory(tmp_path / "liggghts.h5")
    assert b.attrs["engine"] == "liggghts" and b.attrs["engine_version"].startswith("LIGGGHTS")
    assert b.attrs["scene"] == scene.text and b.attrs["scene_path"] == "floor.toml"
    assert b.attrs["dt"] == a.attrs["dt"] and b.attrs["model_differences"] == "none"
    assert b.step[0] == 0 and np.array_equal(a.step, b.step)
    np.testing.assert_array_equal(b.position[0], scene.particles.position)
    np.testing.assert_array_equal(b.mass, a.mass)
    assert_like_for_like(a, b)
    np.testing.assert_allclose(b.kinetic_energy, a.kinetic_energy, rtol=1e-8)
    np.testing.assert_array_equal(b.velocity[:, 1], 0.0)  # the fixed particle stays put
    assert not list(tmp_path.glob("*.partial"))

PERIODIC = """
[box]
lo = [0.0, -0.01, -0.01]
hi = [0.02, 0.01, 0.01]
periodic = [true, false, true]
[[particles]]
position = [0.0195, 0.0, 0.0095]
velocity = [0.4, 0.01, 0.5]
angular_velocity = [5.0, 0.0, 0.0]
radius = 0.002
[[particles]]
position = [0.0033, 0.0006, 0.0093]
velocity = [-0.4, 0.0, 0.0]
radius = 0.0015
"""

def test_periodic_box_wraps_like_numba(liggghts, tmp_path):
    """Two particles meet across the periodic x boundary, one crosses z; wrapped, image counts as in Numba."""
    a, b = run_both("liggghts", BASE.replace("duration = 2.0e-4", "duration = 1.2e-3") + PERIODIC, tmp_path)
    assert b.periodic == (True, False, True)
    assert (b.position[:, :, 0] >= 0.0).all() and (b.position[:, :, 0] < 0.02).all()
    assert (b.position[:, :, 2] >= -0.01).all() and (b.position[:, :, 2] < 0.01).all()
    assert b.image[:, 0, 2].max() == 1  # particle 0 crossed z
    np.testing.assert_array_equal(a.image, b.image)
    assert np.abs(b.velocity[-1, 1] - b.velocity[0, 1]).max() > 0.1  # they did collide
    assert_like_for_like(a, b)

# A hopper plate (20 mm at 30 deg) across a periodic depth of 3 mm, as the curtain's plates: as two triangles
# LIGGGHTS aborted at the setup of the run ("assertion failed (./src/region_neighbor_list_I.h:165)": the
# triangles' periodic images fell outside its mesh-topology bins), so render.py cuts such plates into tiles.
PLATE_ACROSS_PERIODIC_DEPTH = """
[gravity]
acceleration = [0.0, -9.81, 0.0]
[box]
lo = [-0.03, -0.01, 0.0]
hi = [0.01, 0.02, 0.003]
periodic = [false, false, true]
[[walls.segment]]
corner = [0.0, 0.0, 0.0]
edge1 = [-0.017320508075688773, 0.01, 0.0]
edge2 = [0.0, 0.0, 0.003]
[[particles]]
position = [-0.0082, 0.00556, 0.0027]
velocity = [0.0, 0.0, 0.3]
radius = 0.0005
"""

def test_plate_across_a_short_periodic_depth_like_numba(liggghts, tmp_path):
    """The bead slides down the tiled plate and across the periodic z boundary: LIGGGHTS loads it, as Numba runs."""
    text = (BASE.replace("duration = 2.0e-4", "duration = 2.0e-2").replace("2.0e-5", "1.0e-3")
            + PLATE_ACROSS_PERIODIC_DEPTH)
    render_scene(parse_scene(text), tmp_path / "deck")
    assert (tmp_path / "deck" / "segment_1.stl").read_text().count("facet normal") > 2  # tiled
    a, b = run_both("liggghts", text, tmp_path)
    assert b.image[-1, 0, 2] >= 1 and (b.position[:, 0, 2] < 0.003).all()  # crossed z, wrapped
    height = b.position[:, 0, :2] @ np.array([0.5, np.sqrt(0.75)])  # over the plate's plane, along its normal
    assert height.min() > 0.45e-3 and height[-1] < 0.501e-3  # landed on the plate, rests on it, never through
    assert b.position[-1, 0, 0] > b.position[0, 0, 0] + 0.3e-3  # and slid down it (towards +x)
    assert_like_for_like(a, b)

DRAG = """
[material]
density = 2500.0
restitution = 0.9
[contact]
normal_stiffness = 1.0e4
variant = "liggghts"
[time]
duration = 0.05
output_interval = 1.0e-3
[gravity]
acceleration = [0.0, -9.81, 0.0]
[drag]
lo = [-1.0, -1.0, -1.0]
hi = [1.0, 0.0, 1.0]
terminal_velocity = 0.2
[[particles]]
position = [0.0, 0.002, 0.0]
velocity = [0.1, 0.0, 0.0]
radius = 0.001
"""

def test_drag_zone_like_numba(liggghts, tmp_path):
    a, b = run_both("liggghts", DRAG, tmp_path)
    assert_like_for_like(a, b, tol=1e-10)
    assert np.linalg.norm(b.velocity[-1, 0]) == pytest.approx(0.2, rel=0.02)  # terminal velocity

def test_cli_runs_liggghts(liggghts, tmp_path):
    path = tmp_path / "floor.toml"
    path.write_text(BASE + FLOOR)
    out = tmp_path / "run.h5"
    assert cli.main(["run", str(path), "--engine", "liggghts", "--out", str(out), "--quiet"]) == 0
    assert read_trajectory(out).attrs["scene_path"] == str(path)

def test_two_ranks_match_one(liggghts, tmp_path):
    if shutil.which("mpirun") is None:
        pytest.skip("mpirun is not installed")
    scene = parse_scene(BASE + FLOOR)
    run_liggghts(scene, tmp_path / "one.h5", progress=False)
    run_liggghts(scene, tmp_path / "two.h5", progress=False, ranks=2)
    one, two = read_trajectory(tmp_path / "one.h5"), read_trajectory(tmp_path / "two.h5")
    assert two.attrs["ranks"] == 2
    assert_like_for_like(two, one, tol=1e-12)

def test_liggghts_error_is_surfaced_and_no_file_left(liggghts, tmp_path, monkeypatch):
    def broken_render(scene, folder, **kw):
        rendered = render_scene(scene, folder, **kw)
        with open(folder / "walls.in", "a") as f:
            f.write("fix broken all no_such_fix_style\n")
        return rendered
    monkeypatch.setattr(runner_module, "render_scene", broken_render)
    out = tmp_path / "run.h5"
    with pytest.raises(LiggghtsError, match="ERROR: Invalid fix style"):
        run_liggghts(parse_scene(BASE + FLOOR), out, progress=False)
    assert not out.exists() and not list(tmp_path.glob("*.partial"))

def test_missing_binary_names_the_install_command(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("PATH", str(tmp_path))
    with pytest.raises(LiggghtsError, match="apt-get install -y --no-install-recommends liggghts"):
        run_liggghts(parse_scene(BASE + FLOOR), tmp_path / "run.h5", progress=False)
    path = tmp_path / "floor.toml"
    path.write_text(BASE + FLOOR)
    assert cli.main(["run", str(path), "--engine", "liggghts", "--out", str(tmp_path / "r.h5")]) == 2
    assert "apt-get install" in capsys.readouterr().err

def test_oblique_infinite_plane_is_refused(tmp_path):
    text = BASE + """
[[walls.plane]]
point = [0.0, 0.0, 0.0]
normal = [0.0, 1.0, 1.0]
[[particles]]
position = [0.0, 0.01, 0.01]
radius = 0.002
"""
    with pytest.raises(SceneError, match="not along x, y or z"):
        render_scene(parse_scene(text), tmp_path)

def test_inexpressible_scene_is_declared(tmp_path):
    text = (BASE + FLOOR).replace('variant = "liggghts"', 'variant = "paper"').replace(
        "steps_per_collision = 50", 'steps_per_collision = 50\nintegrator = "rk2"')
    rendered = render_scene(parse_scene(text), tmp_path)
    assert any("rk2" in line for line in rendered.model_differences)
    assert any("paper" in line for line in rendered.model_differences)
    deck = (tmp_path / "explicit.in").read_text()
    assert deck.startswith("# MODEL DIFFERENCES") and "rk2" in deck and "rk2" in (tmp_path / "params.in").read_text()

def test_none_and_frictionless_use_zero_friction_not_tangential_damping_off(tmp_path):
    for text in ((BASE + FLOOR).replace('"history"', '"none"'), (BASE + FLOOR).replace("0.3", "0.0")):
        render_scene(parse_scene(text), tmp_path)
        params = (tmp_path / "params.in").read_text()
        assert "variable tangential index no_history" in params and "variable mu index 0.0" in params
        assert "tangential_damping off" not in (tmp_path / "explicit.in").read_text()

def test_many_particles_periodic_like_numba(liggghts, tmp_path):
    """60 unequal beads falling on a floor in an x-z periodic box: many simultaneous contacts, frozen ones too."""
    rng = np.random.default_rng(7)
    text = BASE.replace("duration = 2.0e-4", "duration = 3.0e-2").replace("output_interval = 2.0e-5",
                                                                         "output_interval = 1.0e-3") + """
[gravity]
acceleration = [0.0, -9.81, 0.0]
[box]
lo = [0.0, -0.01, 0.0]
hi = [0.024, 0.1, 0.018]
periodic = [true, false, true]
[[walls.plane]]
point = [0.0, 0.0, 0.0]
normal = [0.0, 1.0, 0.0]
"""
    for i in range(4):
        for k in range(3):
            text += f"[[particles]]\nposition = [{0.003 + 0.006 * i}, 0.0015, {0.003 + 0.006 * k}]\n" \
                    "radius = 0.0015\nfixed = true\n"
            for j in range(1, 5):
                v = [float(c) for c in rng.normal(0.0, 0.1, 3)]
                r = 0.0014 * (1.0 + 0.1 * rng.random())
                text += f"[[particles]]\nposition = [{0.003 + 0.006 * i}, {0.0015 + 0.0045 * j}, " \
                        f"{0.003 + 0.006 * k}]\nvelocity = {v}\nradius = {r}\n"
    a, b = run_both("liggghts", text, tmp_path)
    np.testing.assert_array_equal(a.image, b.image)
    spinning = (np.linalg.norm(b.angular_velocity[-1], axis=1) > 1.0).sum()
    assert spinning > 20  # they start without spin: friction at many contacts
    assert_like_for_like(a, b)
    np.testing.assert_allclose(b.kinetic_energy, a.kinetic_energy, rtol=1e-8)
