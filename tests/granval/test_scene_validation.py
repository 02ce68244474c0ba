"""Scene files: the README's minimal file runs as written; every bad value gets one clear error naming the key."""
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

from granval.scene import SceneError, load_scene, parse_scene

ROOT = Path(__file__).parents[2]
MINIMAL = (ROOT / "scenes" / "bounce.toml").read_text()


def test_minimal_scene_loads_as_written():
    scene = load_scene(ROOT / "scenes" / "bounce.toml")
    assert scene.material.restitution == 0.97
    assert scene.contact.tangential == "history" and scene.contact.variant == "paper"
    assert scene.particles.count == 1 and scene.planes[0].normal.tolist() == [0.0, 1.0, 0.0]


@pytest.mark.parametrize("old,new,words", [
    ("radius = 0.0015", "radius = -0.0015", ["radius", "-0.0015", "(0.0, inf]"]),
    ("restitution = 0.97", "restitution = 1.5", ["restitution", "1.5", "(0.0, 1.0]"]),
    ("restitution = 0.97", "restitution = 0.0", ["restitution", "(0.0, 1.0]"]),
    ("normal = [0.0, 1.0, 0.0]", "normal = [0.0, 0.0, 0.0]", ["normal", "non-zero length"]),
    ("friction = 0.092", "friction = 0.092\ncolour = 3", ["unknown key", "colour", "density"]),
    ("friction = 0.092", "friction = -1", ["friction", "[0.0, inf]"]),
    ('tangential = "history"', 'tangential = "spring"', ["tangential", '"none"', '"static"', '"history"']),
    ('variant = "paper"', 'variant = "mercury"', ["variant", '"liggghts"', '"lammps"']),
    ('integrator = "verlet"', 'integrator = "euler"', ["integrator", '"rk2"']),
    ("normal_stiffness = 1.0e5", "normal_stiffness = 0", ["normal_stiffness", "(0.0, inf]"]),
    ("steps_per_collision = 50", "steps_per_collision = 2", ["steps_per_collision", "[4.0, inf]"]),
    ("duration = 2.0e-3", "duration = 2.0e-6", ["output_interval", "duration"]),
    ("position = [0.0, 0.0016, 0.0]", "position = [0.0, 0.0016]", ["position", "three"]),
    ("position = [0.0, 0.0016, 0.0]", "position = [0.0, -0.0016, 0.0]", ["behind", "walls.plane"]),
    ("density = 2600.0", 'density = "heavy"', ["density", "heavy"]),
    ("[gravity]", "[gravty]", ["unknown key", "gravty"]),
])
def test_bad_values_name_the_key_and_the_allowed_range(old, new, words):
    assert old in MINIMAL
    with pytest.raises(SceneError) as err:
        parse_scene(MINIMAL.replace(old, new, 1), "bad.toml")
    message = str(err.value)
    assert message.startswith("bad.toml: ")
    for word in words:
        assert word in message


def test_periodic_box_shorter_than_two_cutoffs_is_refused():
    text = MINIMAL + "[box]\nlo = [0.0, 0.0, 0.0]\nhi = [0.005, 0.01, 0.01]\nperiodic = [true, false, false]\n"
    with pytest.raises(SceneError, match="periodic length along axis x"):
        parse_scene(text)


def test_segment_with_parallel_edges_is_refused():
    text = MINIMAL + "[[walls.segment]]\ncorner = [0, 0, 0]\nedge1 = [1, 0, 0]\nedge2 = [2, 0, 0]\n"
    with pytest.raises(SceneError, match="zero area"):
        parse_scene(text)


def granval(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "granval.cli", *args], capture_output=True, text=True, cwd=cwd)


def test_cli_plan_prints_effects_and_dt():
    out = granval("plan", str(ROOT / "scenes" / "bounce.toml"))
    assert out.returncode == 0, out.stderr
    assert "tangential spring with history" in out.stdout
    assert "drag zone (Eq. 18): off" in out.stdout
    assert "dt = tau/N" in out.stdout


def test_cli_run_writes_h5md(tmp_path):
    out = tmp_path / "run.h5"
    result = granval("run", str(ROOT / "scenes" / "bounce.toml"), "--engine", "numba", "--out", str(out), "--quiet")
    assert result.returncode == 0, result.stderr
    with h5py.File(out) as f:
        for name in ("position", "velocity", "angular_velocity"):
            for part in ("step", "time", "value"):
                assert f"particles/all/{name}/{part}" in f
        assert f["particles/all/position/value"].shape == (201, 1, 3)
        assert f["particles/all/radius"][0] == 0.0015
        assert "observables/kinetic_energy/value" in f
        assert "[material]" in f["parameters/granval"].attrs["scene"]
        assert f["parameters/granval"].attrs["engine"] == "numba"
        assert list(f["h5md"].attrs["version"]) == [1, 1]
        ke = f["observables/kinetic_energy/value"][()]
    assert np.all(ke > 0)


def test_cli_bad_scene_is_one_clear_error_and_keeps_an_earlier_run(tmp_path):
    good = tmp_path / "run.h5"
    assert granval("run", str(ROOT / "scenes" / "bounce.toml"), "--out", str(good), "--quiet").returncode == 0
    before = good.read_bytes()
    bad = tmp_path / "bad.toml"
    bad.write_text(MINIMAL.replace("restitution = 0.97", "restitution = 1.5"))
    result = granval("run", str(bad), "--out", str(good))
    assert result.returncode == 2
    assert "Traceback" not in result.stderr
    assert "restitution = 1.5" in result.stderr and "(0.0, 1.0]" in result.stderr
    assert good.read_bytes() == before


def test_cli_missing_scene_file(tmp_path):
    result = granval("plan", str(tmp_path / "nope.toml"))
    assert result.returncode == 2 and "scene file not found" in result.stderr
