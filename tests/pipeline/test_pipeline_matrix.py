"""The run matrix is defined once (granval/matrix.toml, expanded by granval/matrix.py): the ci preset's runs and
commands are the pinned ones (tests/data/pipeline_matrix_ci.txt), both from the expansion and from the Makefile that
includes its rules; a case added to a copy of the file alone is run by `make appendix-a`, its pairs compared and its
case, figures and statistics given to the report; a bad key is one error naming it. Dry runs only (make -n): nothing
is simulated."""
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from appendix_ci import clean_env
from granval import matrix
from granval.schema import SceneError

ROOT = Path(__file__).parents[2]
GRANVAL = f"{sys.executable} -m granval.cli"
PINNED = ROOT / "tests/data/pipeline_matrix_ci.txt"
KINDS = re.compile(r"^granval (run|settle|stats|figure (matrix|sweep)) ")
HELD_OUT = '''
[[appendix_a.cases]]
scene = "channel_smooth"
angle = 65.5
label = "held-out case: the smooth channel at alpha = 65.5 deg"
'''


def pinned() -> set[str]:
    return {line for line in PINNED.read_text().splitlines() if line and not line.startswith("#")}


def make(*args, runs: Path, env=None) -> subprocess.CompletedProcess:
    if shutil.which("make") is None:
        pytest.fail("make is not installed: the pipeline needs it")
    done = subprocess.run(["make", "-C", str(ROOT), f"RUNS={runs}", f"VENV_PYTHON={sys.executable}",
                           f"GRANVAL={GRANVAL}", *args], capture_output=True, text=True,
                          env=dict(clean_env(), **(env or {})), timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    return done


def commands(stdout: str, runs: Path) -> set[str]:
    """make -n's lines as the pinned file writes them: granval for the command, runs/ for the folder."""
    out = set()
    for line in stdout.splitlines():
        line = " ".join(line.split()).replace(GRANVAL, "granval").replace(str(runs), "runs")
        if KINDS.match(line):
            out.add(line)
    return out


def test_the_ci_expansion_gives_the_pinned_runs_and_commands():
    x = matrix.load().expand("ci")
    got = {" ".join(r.command()) for r in x.runs.values()} | {" ".join(b.command()) for b in x.beds().values()}
    want = {line for line in pinned() if re.match(r"^granval (run|settle) ", line)}
    assert got == want
    # Figs. 13-14, LAMMPS' history run in the smooth channel, Fig. 12, Fig. 2, curtain, k_n, soft
    assert len(x.runs) == 2 * 3 * 6 + 3 + 3 * 7 + 4 + 1 + 3 + 4
    assert all(re.fullmatch(r"ci/[\w.-]+\.r[123]\.(numba|liggghts|lammps)-[\w.-]+", path) for path in x.runs)
    assert {p for p, r in x.runs.items() if r.tag.engine == "lammps"} == \
        {f"ci/channel_smooth.r{k}.lammps-history" for k in (1, 2, 3)}


def test_the_makefile_runs_the_pinned_commands(tmp_path):
    runs = tmp_path / "runs"
    done = make("-n", "-B", "appendix-a", "curtain", "rose-tanaka", "PRESET=ci", runs=runs)
    assert commands(done.stdout, runs) == pinned()


def test_liggghts_ranks_and_the_launcher_reach_the_generated_rules(tmp_path):
    runs = tmp_path / "runs"
    done = make("-n", "appendix-a", "PRESET=ci", "LIGGGHTS_NP=4", "LAMMPS_NP=3", "RUN_LAUNCHER=launch", runs=runs)
    lines = [" ".join(line.split()) for line in done.stdout.splitlines() if re.search(r"granval\.cli (run|settle) ",
                                                                                      line)]
    assert len(lines) == 2 * 3 * 6 + 3 + 3 * 7 + 3 * 3 and all(line.startswith(f"launch {GRANVAL} ") for line in lines)
    assert {("--np 4" in line) for line in lines if "--engine liggghts" in line} == {True}
    assert {("--np 3" in line) for line in lines if "--engine lammps" in line} == {True}
    assert not [line for line in lines if "--np" in line and not re.search("--engine (liggghts|lammps)", line)]


def test_the_include_is_remade_only_when_its_file_or_arguments_change(tmp_path):
    runs = tmp_path / "runs"
    make("-n", "appendix-a", "PRESET=ci", runs=runs)
    assert "matrix make" not in make("-n", "appendix-a", "PRESET=ci", runs=runs).stdout
    two = make("-n", "appendix-a", "PRESET=ci", "REPLICAS=1 2", runs=runs).stdout
    assert "matrix make" in two and ".r2." in two and ".r3." not in two
    assert "--replicas 1 2" in (runs / "ci/matrix.mk").read_text()
    assert "matrix make" not in make("-n", "clean", runs=tmp_path / "other").stdout
    assert not (tmp_path / "other").exists()


def test_a_held_out_case_added_to_the_matrix_file_alone_is_run_compared_and_reported(tmp_path):
    held = tmp_path / "matrix.toml"
    held.write_text(matrix.MATRIX_FILE.read_text() + HELD_OUT)
    case = "channel_smooth-a65.5"
    m = matrix.load(held)
    x = m.expand("ci")
    names = {p.split("/", 1)[1] for p in x.runs if case in p}
    # every model the file gives, but those ci runs elsewhere only ([appendix_a.restricted.ci]: LAMMPS)
    tags = [t for t in m.tags if t not in m.restricted["ci"]]
    assert names == {f"{case}.r{k}.{t}" for k in (1, 2, 3) for t in tags} and len(tags) == 6
    assert {p.split("/", 1)[1] for p in x.runs if case not in p} == \
        {p.split("/", 1)[1] for p in matrix.load().expand("ci").runs}
    kinds = {p.kind for p in x.pairs(case, m.tags)}
    assert kinds == {"model", "same-law", "reference", "variant"} and len(x.pairs(case, m.tags)) == len(m.pairs)
    assert {p.kind for p in x.pairs(case, tags)} == {"model", "same-law", "variant"}   # what ci compares there

    # the Makefile, given that file: its beds at the case's angle, its runs, statistics, verdicts and pictures
    runs = tmp_path / "runs"
    out = make("-n", "report", "PRESET=ci", f"MATRIX_FILE={held}", f"BUILD={tmp_path / 'build'}", runs=runs).stdout
    for k in (1, 2, 3):
        assert re.search(rf"settle \S+channel_smooth\.toml --preset ci --angle 65\.5 --replica {k} .*"
                         rf"--out {runs}/ci/{case}\.r{k}\.settled\.h5", out)
        for tag in tags:
            assert f"--out {runs}/ci/{case}.r{k}.{tag}.h5" in out
    assert f"{case}.r1.lammps-history" not in out
    agreement = next(line for line in out.splitlines() if " agreement " in line)
    assert all(f"{runs}/ci/{case}.r{k}.{t}.stats.json" in agreement for k in (1, 2, 3) for t in tags)
    report = next(line for line in out.splitlines() if " report --preset ci " in line)
    for picture in ("verdicts", "scene", "frames"):
        assert f"{runs}/ci/figures/{picture}-{case}.png" in report
    assert f"--case {case}" in out

    # the report's steps read the file the Makefile names: its label, its cases
    code = ("from granval.reports.appendix_a import CASES, MODEL_CASES; print(CASES[%r]); print(%r in MODEL_CASES)"
            % (case, case))
    label = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                           env=dict(os.environ, GRANVAL_MATRIX=str(held)))
    assert label.returncode == 0, label.stderr
    assert label.stdout.split("\n")[:2] == ["held-out case: the smooth channel at alpha = 65.5 deg", "True"]   # and its model table rows
    assert "export GRANVAL_MATRIX" in (ROOT / "Makefile").read_text()


@pytest.mark.parametrize("edit, named", [
    (('scene = "channel_smooth"\nlabel', 'scene = "channel_smooth"\ncolour = "red"\nlabel'), "unknown key 'colour'"),
    (('"numba-static", "numba-history", "numba-static-liggghtslaw"', '"numba-static", "numba-hist"'),
     "tangential model"),
    (("angle = 49.4", "angle = 95"), "angle = 95"),
    (('"numba-static-kn32", "numba-static-kn0.5"', '"numba-static-kn32", "numba-static-k0.5"'), "'k0.5'"),
    (('kind = "same-law"', 'kind = "same"'), "kind = 'same'"),
    (("replicas = [1, 2, 3]", "replicas = [1, 2.5]"), "whole numbers"),
    (('"lammps-history" = { cases = ["channel_smooth"] }', '"lammps-history" = { cases = ["channel_smoth"] }'),
     "cases = 'channel_smoth'"),
    (('"lammps-static" = { cases = [] }', '"lammps-static" = { case = [] }'), "unknown key 'case'"),
    (('"lammps-static" = { cases = [] }', '"lammps-stat" = { cases = [] }'), "tangential model"),
    (('[rose_tanaka]\nscene = "channel_smooth"\n', '[rose_tanaka]\n'), "missing key 'scene'"),
])
def test_a_bad_key_is_one_error_naming_it(tmp_path, edit, named):
    text = matrix.MATRIX_FILE.read_text()
    assert edit[0] in text
    bad = tmp_path / "matrix.toml"
    bad.write_text(text.replace(edit[0], edit[1], 1))
    with pytest.raises(SceneError, match=re.escape(named)) as err:
        matrix.load(bad)
    assert str(err.value).startswith(str(bad)) and "\n" not in str(err.value)
    done = subprocess.run([sys.executable, "-m", "granval.cli", "matrix", "make", "--matrix", str(bad)],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and done.stderr.count("\n") == 1 and named in done.stderr


def test_run_names_parse_back_to_their_case_replica_and_tag():
    for path, run in matrix.load().expand("quick").runs.items():
        assert matrix.parse_name(f"runs/{path}.stats.json") == (run.bed.case.name, run.bed.replica, run.tag.text)
    assert matrix.parse_name("channel_smooth.numba-static.h5") == ("channel_smooth", 1, "numba-static")
