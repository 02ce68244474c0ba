""""staticcap" (Eq. 16 capped at sticking, the Numba engine's variant: solver/laws.py `capped_friction`) has no
LIGGGHTS or LAMMPS law: each engine's renderer refuses it in one line before writing anything, `granval run`
before a bed settles, and the run matrix in any tag but a numba one."""
import pytest

from granval import cli, matrix
from granval.lammps_inputs.render import LammpsError
from granval.lammps_inputs.render import render_scene as render_lammps
from granval.liggghts_inputs.render import LiggghtsError
from granval.liggghts_inputs.render import render_scene as render_liggghts
from granval.scene import SceneError, parse_scene
from scene_text import scene_toml


def capped_scene() -> str:
    return scene_toml(particles=[dict(position=(0.0, 0.002, 0.0)), dict(position=(0.0, 0.006, 0.0))],
                      planes=[((0, 0, 0), (0, 1, 0))], gravity=(0.0, -9.81, 0.0), friction=0.3,
                      tangential="staticcap")


@pytest.mark.parametrize("render, error, engine", [(render_liggghts, LiggghtsError, "LIGGGHTS"),
                                                   (render_lammps, LammpsError, "LAMMPS")])
def test_the_external_renderers_refuse_staticcap_in_one_line_before_writing(tmp_path, render, error, engine):
    folder = tmp_path / "deck"
    with pytest.raises(error, match=f'tangential = "staticcap".*has no {engine} law') as caught:
        render(parse_scene(capped_scene()), folder)
    assert "\n" not in str(caught.value)
    assert not folder.exists()


@pytest.mark.parametrize("engine", ["liggghts", "lammps"])
def test_granval_run_refuses_staticcap_for_an_external_engine_in_one_line(tmp_path, capsys, engine):
    scene = tmp_path / "scene.toml"
    scene.write_text(capped_scene().replace('tangential = "staticcap"', 'tangential = "static"'))
    out = tmp_path / "run.h5"
    code = cli.main(["run", str(scene), "--engine", engine, "--tangential", "staticcap", "--out", str(out)])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert len(err.splitlines()) == 1 and f"--tangential staticcap: engine {engine} has no such law" in err
    assert not out.exists()


def test_the_run_matrix_takes_staticcap_in_numba_tags_only():
    tag = matrix.parse_tag("numba-staticcap-kn2e3-N20")
    assert tag.tangential == "staticcap"
    for engine in ("liggghts", "lammps"):
        with pytest.raises(SceneError, match="staticcap in a numba tag only"):
            matrix.parse_tag(f"{engine}-staticcap")
