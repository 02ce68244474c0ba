"""Beds at rest or no run (Section 2.4), and run times without the JIT compile.

A bed that has not come to rest by its [settle] cap stops `granval run` and `granval settle` with one line naming
its fastest speed and the cap; --allow-moving-bed lets it run, and the run records it. Every run records its bed's
fastest speed, and its warm run time apart from the compile.
"""
import json
import subprocess
import sys
from pathlib import Path

import pytest

from appendix_ci import appendix_ci, clean_env  # noqa: F401  (the session fixture)
from test_pipeline_make import TINY
from granval.cli import main
from granval.comparison.runstats import run_statistics
from granval.physics import rest_frames
from granval.scene import load_scene
from granval.trajectory import read_trajectory

ROOT = Path(__file__).parents[2]

# the make pipeline test's 300 beads, stopped after 0.05 s of settling: still falling, far from rest
MOVING = (TINY.format(x_hi=0.025).replace("[presets.tiny]", "[presets.moving]")
          .replace("settle.duration = 0.5 ", "settle.duration = 0.05 "))


@pytest.fixture(scope="module")
def moving_scene(tmp_path_factory):
    folder = tmp_path_factory.mktemp("moving")
    scene = folder / "channel_smooth.toml"
    scene.write_text((ROOT / "scenes/channel_smooth.toml").read_text() + MOVING)
    return scene


def granval(capsys, *args):
    code = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return code, out, err


def test_a_bed_not_at_rest_by_the_cap_stops_the_run(moving_scene, tmp_path, capsys):
    run = tmp_path / "run.h5"
    code, _, err = granval(capsys, "run", moving_scene, "--preset", "moving", "--out", run, "--quiet",
                           "--states", tmp_path / "states")
    assert code == 2
    lines = [line for line in err.splitlines() if line.startswith("granval: error")]
    assert len(lines) == 1, err
    assert "not at rest" in lines[0] and "settle.duration" in lines[0] and "--allow-moving-bed" in lines[0]
    assert "= 0.05 s" in lines[0] and "fastest particle moves at" in lines[0]
    assert not run.exists()
    # the moving bed is kept, so the override needs no second settling; the run records that it was allowed
    code, out, err = granval(capsys, "run", moving_scene, "--preset", "moving", "--out", run, "--quiet",
                             "--states", tmp_path / "states", "--allow-moving-bed")
    assert code == 0, err
    assert "reusing" in out and "not at rest" in err
    scene = load_scene(moving_scene, "moving")
    attrs = read_trajectory(run).attrs
    assert attrs["allow_moving_bed"] and not attrs["settled_at_rest"]
    assert attrs["settled_max_speed"] > scene.settle.rest_speed
    assert attrs["settled_time"] == pytest.approx(0.05, abs=0.012)
    info = run_statistics(run, "moving")["info"]
    assert info["allow_moving_bed"] is True and info["settled_at_rest"] is False
    assert info["settled_max_speed"] == attrs["settled_max_speed"]
    assert info["settle_rest_speed"] == scene.settle.rest_speed and info["settle_cap"] == 0.05


def test_granval_settle_refuses_a_moving_bed_and_run_refuses_to_open_one(moving_scene, tmp_path, capsys):
    bed = tmp_path / "bed.settled.h5"
    code, _, err = granval(capsys, "settle", moving_scene, "--preset", "moving", "--out", bed, "--quiet")
    assert code == 2 and "not at rest" in err and not bed.exists()   # make's target stays absent
    code, out, _ = granval(capsys, "settle", moving_scene, "--preset", "moving", "--out", bed, "--quiet",
                           "--allow-moving-bed")
    assert code == 0 and "NOT at rest" in out and bed.exists()
    run = tmp_path / "run.h5"
    code, _, err = granval(capsys, "run", moving_scene, "--preset", "moving", "--settled", bed, "--out", run,
                           "--quiet")
    assert code == 2 and str(bed) in err and "not at rest" in err and not run.exists()


def test_rest_lasts_as_long_as_a_bead_takes_to_fall_one_diameter():
    # ci channel: D = 3 mm, sqrt(2 D / g) = 0.025 s, frames 1/90 s apart: below rest_speed at 4 frames in a row
    assert rest_frames(load_scene(ROOT / "scenes/channel_smooth.toml", "ci")) == 4
    # quick: frames 1/30 s apart, one interval already spans the fall
    assert rest_frames(load_scene(ROOT / "scenes/channel_smooth.toml", "quick")) == 2


def test_run_statistics_carry_the_bed_and_the_warm_run_time(appendix_ci):
    folder = appendix_ci("channel_smooth.r1.numba-static.stats.json")
    info = json.loads((folder / "channel_smooth.r1.numba-static.stats.json").read_text())["info"]
    assert info["settled_at_rest"] is True and info["allow_moving_bed"] is False
    assert 0 <= info["settled_max_speed"] < info["settle_rest_speed"]
    assert info["run_seconds"] > 0 and info["compile_seconds"] > 0
    assert info["particle_steps_per_s"] == pytest.approx(info["steps"] * info["particles"] / info["run_seconds"])


def test_run_time_excludes_the_jit_compile(tmp_path):
    """A cold kernel cache: the compile (tens of seconds) goes to compile_seconds, not into the run's time."""
    env = dict(clean_env(), GRANVAL_KERNEL_CACHE=str(tmp_path / "kernels"), NUMBA_CACHE_DIR=str(tmp_path / "numba"))
    run = tmp_path / "bounce.h5"
    done = subprocess.run([sys.executable, "-m", "granval.cli", "run", str(ROOT / "scenes/bounce.toml"), "--out",
                           str(run), "--quiet"], capture_output=True, text=True, env=env, timeout=600)
    assert done.returncode == 0, done.stderr
    assert list((tmp_path / "kernels").glob("granval_kernels_*.py")), "the kernels were not compiled afresh"
    attrs = read_trajectory(run).attrs
    run_s, compile_s = float(attrs["run_seconds"]), float(attrs["compile_seconds"])
    # a bead's 200 frames run in a fraction of a second; compiling the kernel set takes seconds
    assert compile_s > 1.0 and run_s < 0.2 * compile_s, (run_s, compile_s)
    assert f"in {run_s:.2f} s" in done.stdout and f"{compile_s:.2f} s more" in done.stdout
