"""The run matrix's tag word rk2 (granval/matrix.py parse_tag): `--integrator rk2` on the run's command, in Numba
tags only; an external engine's rk2 tag is refused by the loader in one line naming it (issue 39: each ladder point
a (k_n, N, integrator, friction model))."""
from __future__ import annotations

import re

import pytest

from granval import matrix
from granval.schema import SceneError


def test_the_tag_word_rk2_is_the_runs_integrator_in_numba_tags_only():
    tag = matrix.parse_tag("numba-static-kn1e5-N15-rk2")
    assert tag.options == ("--stiffness", "1e5", "--steps-per-collision", "15", "--integrator", "rk2")
    assert "--integrator" not in matrix.parse_tag("numba-static-kn1e5-N15").options
    for engine in ("liggghts", "lammps"):
        with pytest.raises(SceneError, match=f"tag = '{engine}-history-kn2e3-N15-rk2'.*numba tag only"):
            matrix.parse_tag(f"{engine}-history-kn2e3-N15-rk2")
    with pytest.raises(SceneError, match="rk2.*not 'rk4'"):
        matrix.parse_tag("numba-static-rk4")


def test_the_matrix_loader_refuses_an_external_engines_rk2_tag_in_one_line_naming_it(tmp_path):
    text = matrix.MATRIX_FILE.read_text()
    old = '"liggghts-history-kn2e3-N15", "numba-history-liggghtslaw-kn2e3-N15",'
    assert old in text
    bad = tmp_path / "matrix.toml"
    bad.write_text(text.replace(old, '"liggghts-history-kn2e3-N15-rk2", "numba-history-liggghtslaw-kn2e3-N15",', 1))
    with pytest.raises(SceneError) as err:
        matrix.load(bad)
    said = str(err.value)
    assert said.startswith(str(bad)) and "\n" not in said
    assert re.search(r"\[soft\.presets\.quick\] runs\[\d+\]: tag = 'liggghts-history-kn2e3-N15-rk2'", said), said
    # the file as shipped loads, and its RK2 runs are Numba's
    runs = [r for p in ("ci", "flow", "quick") for r in matrix.load().expand(p).runs.values()
            if "--integrator" in r.tag.options]
    assert runs and {r.tag.engine for r in runs} == {"numba"}
    assert not [r for r in matrix.load().expand("ci").runs.values() if "--integrator" in r.tag.options]
