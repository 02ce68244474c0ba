"""The make pipeline redoes nothing when nothing changed, and only the changed scene's targets when one did.

Tiny copies of the two channel scenes (a `tiny` preset: 300 beads, a quarter second) in a temporary SCENES folder;
the real Makefile, with RUNS and SCENES pointed at the temporary folder.
"""
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from appendix_ci import clean_env
from tiny_preset import TINY

ROOT = Path(__file__).parents[2]

ROUGH_WALLS = ("rough_wall = [{ point = [-0.025, 0.0257, 0.0], normal = [1.0, 0.0, 0.0], u = [0.0, 1.0, 0.0], "
               "v = [0.0, 0.0, 1.0], u_range = [0.0, 0.04], v_range = [0.0015, 0.0203], diameter = 0.003 }, "
               "{ point = [0.025, 0.0257, 0.0], normal = [-1.0, 0.0, 0.0], u = [0.0, 1.0, 0.0], "
               "v = [0.0, 0.0, 1.0], u_range = [0.0, 0.04], v_range = [0.0015, 0.0203], diameter = 0.003 }]\n")


def make(tmp_path, *args, check=True):
    cmd = ["make", "-C", str(ROOT), f"RUNS={tmp_path / 'runs'}", f"SCENES={tmp_path / 'scenes'}", "PRESET=tiny",
           f"VENV_PYTHON={sys.executable}", f"GRANVAL={sys.executable} -m granval.cli", *args]
    return subprocess.run(cmd, capture_output=True, text=True, env=clean_env(), check=check, timeout=600)


@pytest.fixture(scope="module")
def pipeline(tmp_path_factory):
    if shutil.which("make") is None:
        pytest.skip("make is not installed")
    tmp = tmp_path_factory.mktemp("pipeline")
    scenes = tmp / "scenes"
    scenes.mkdir()
    (scenes / "channel_smooth.toml").write_text((ROOT / "scenes/channel_smooth.toml").read_text()
                                                + TINY.format(x_hi=0.025))
    (scenes / "channel_rough.toml").write_text((ROOT / "scenes/channel_rough.toml").read_text()
                                               + TINY.format(x_hi=0.0219) + ROUGH_WALLS)
    runs = tmp / "runs" / "tiny"
    targets = [str(runs / f"{case}.r1.numba-static.stats.json") for case in ("channel_smooth", "channel_rough")]
    first = make(tmp, "-j2", *targets)
    return tmp, runs, targets, first


def test_first_make_settles_runs_and_takes_statistics(pipeline):
    tmp, runs, targets, first = pipeline
    for case in ("channel_smooth", "channel_rough"):
        assert (runs / f"{case}.r1.settled.h5").exists()
        assert (runs / f"{case}.r1.numba-static.h5").exists()
        assert (runs / f"{case}.r1.numba-static.stats.json").exists()
    assert not list(runs.glob("*.partial")), "a finished pipeline leaves no partial files"


def test_second_make_redoes_nothing(pipeline):
    tmp, runs, targets, _ = pipeline
    assert make(tmp, "-q", *targets, check=False).returncode == 0      # -q: 0 when everything is up to date
    assert not [line for line in make(tmp, "-n", *targets).stdout.splitlines() if "granval" in line]


def test_a_changed_scene_redoes_only_its_own_targets(pipeline):
    tmp, runs, targets, _ = pipeline
    smooth = {p.name: p.stat().st_mtime_ns for p in runs.glob("channel_smooth.*")}
    rough_text = (tmp / "scenes/channel_rough.toml").read_text()
    (tmp / "scenes/channel_rough.toml").write_text(rough_text.replace("restitution = 0.97", "restitution = 0.96", 1))
    planned = [line for line in make(tmp, "-n", *targets).stdout.splitlines() if "granval" in line]
    assert any("channel_rough.r1.settled.h5" in line for line in planned)  # e is a scene change: settle again
    assert not any("channel_smooth" in line for line in planned)
    make(tmp, *targets)
    assert make(tmp, "-q", *targets, check=False).returncode == 0
    assert {p.name: p.stat().st_mtime_ns for p in runs.glob("channel_smooth.*")} == smooth
