"""`granval run --integrator` (issue 39): the override reaches the engine and the run's record; the external
engines, which have velocity Verlet alone, refuse RK2 in one line."""
from pathlib import Path

import pytest

from granval import cli
from granval.overrides import overrides_of, scene_of_run, with_model
from granval.physics import time_step
from granval.scene import SceneError, load_scene
from granval.trajectory import read_trajectory

BOUNCE = Path(__file__).resolve().parents[2] / "scenes" / "bounce.toml"


def test_with_model_sets_the_integrator_through_time_and_notes_it():
    scene = load_scene(BOUNCE)
    assert scene.time.integrator == "verlet"
    rk2 = with_model(scene, integrator="rk2")
    assert rk2.time.integrator == "rk2" and dict(rk2.overrides) == dict(integrator="rk2")
    assert rk2.time.steps_per_collision == scene.time.steps_per_collision and rk2.text == scene.text
    # tau/N is the integrator's too: the same dt, held to RK2's own stability limit
    assert time_step(rk2).dt == time_step(scene).dt
    assert time_step(rk2).stability_limit != time_step(scene).stability_limit
    with pytest.raises(SceneError, match=r"--integrator 'rk4': use one of verlet, rk2"):
        with_model(scene, integrator="rk4")


def test_run_with_rk2_records_it_and_the_engine_steps_with_it(tmp_path, capsys):
    out = tmp_path / "bounce.h5"
    assert cli.main(["run", str(BOUNCE), "--integrator", "rk2", "--duration", "5e-4", "--out", str(out),
                     "--quiet"]) == 0
    attrs = read_trajectory(out).attrs
    assert attrs["integrator"] == "rk2"                      # what the engine ran with
    assert overrides_of(attrs) == dict(integrator="rk2", duration="0.0005")
    ran = scene_of_run(attrs)
    assert ran.time.integrator == "rk2"                      # the scene read back from the run is the one run
    expected = time_step(with_model(load_scene(BOUNCE), integrator="rk2", duration=5e-4))
    assert float(attrs["dt"]) == pytest.approx(expected.dt, rel=1e-12)
    assert int(attrs["steps"]) == expected.total_steps


@pytest.mark.parametrize("engine", ["liggghts", "lammps"])
def test_an_external_engine_refuses_rk2_in_one_line(tmp_path, capsys, engine):
    out = tmp_path / f"bounce.{engine}.h5"
    assert cli.main(["run", str(BOUNCE), "--engine", engine, "--integrator", "rk2", "--out", str(out),
                     "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert err == (f"granval: error: --integrator rk2: engine {engine} has verlet only (fix nve/sphere); "
                   "use --integrator verlet or --engine numba")
    assert not out.exists() and not list(tmp_path.iterdir())     # refused before anything is written


def test_an_unknown_integrator_is_refused_naming_the_allowed_ones(capsys):
    with pytest.raises(SystemExit) as exit_:
        cli.main(["run", str(BOUNCE), "--integrator", "euler", "--out", "x.h5"])
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert "--integrator" in err and "'verlet'" in err and "'rk2'" in err
