"""Statistics take what the run knows from the scene stored in it (window, slit plane, start, the depth between
the glass walls); options only override. A bed granval run saved is accepted by --settled. Every command that
reads a run, a bed or a CSV names an unreadable file and why in one line (exit 2, no traceback)."""
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from appendix_ci import appendix_ci  # noqa: F401  (the session fixture)
from granval.trajectory import read_trajectory
from profile_csv import read_profile

ROOT = Path(__file__).parents[2]
# the draining hopper without a box (walls only), a few hundred beads for a fifth of a second
TINY = """
[presets.tiny]
contact.normal_stiffness = 2.0e3
time.steps_per_collision = 20
time.duration = 0.2
time.output_interval = 0.011111111111111111
hopper.slit = 0.009
sample.count = 300
sample.region_hi = [0.025, 0.05, 0.0218]
walls.plane = [{ point = [-0.025, 0.0, 0.0], normal = [1.0, 0.0, 0.0] }, { point = [0.025, 0.0, 0.0], normal = [-1.0, 0.0, 0.0] }, { point = [0.0, 0.0, 0.0], normal = [0.0, 0.0, 1.0] }, { point = [0.0, 0.0, 0.0218], normal = [0.0, 0.0, -1.0] }, { point = [0.0, -0.08, 0.0], normal = [0.0, 1.0, 0.0] }]
settle.duration = 0.4       # the cap: the bed comes to rest before it
settle.rest_speed = 0.05
statistics.start = 0.05
"""


def granval(*args, check=False):
    done = subprocess.run([sys.executable, "-m", "granval.cli", *map(str, args)], capture_output=True, text=True,
                          timeout=600)
    assert not check or done.returncode == 0, done.stderr
    return done


def one_line_error(done, *words):
    assert done.returncode == 2, (done.returncode, done.stderr)
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in done.stderr, done.stderr
    for word in words:
        assert word in lines[0], (word, lines[0])


@pytest.fixture(scope="module")
def hopper(tmp_path_factory):
    folder = tmp_path_factory.mktemp("hopper")
    scene = folder / "hopper_drain.toml"
    scene.write_text((ROOT / "scenes/hopper_drain.toml").read_text() + TINY)
    run = folder / "drain.h5"
    granval("run", scene, "--preset", "tiny", "--states", folder / "states", "--out", run, "--quiet", check=True)
    return folder, scene, run


def test_stats_of_a_hopper_drain_run_takes_depth_slit_and_start_from_its_scene(hopper, tmp_path):
    _, _, run = hopper
    done = granval("stats", run, "--out", tmp_path / "p.csv", check=True)
    assert "depth from the glass walls" in done.stdout and "t_start from [statistics] start" in done.stdout
    assert "mass flow rate through y = 0 m" in done.stdout
    assert "from t = 0.05 s" in done.stdout and "depth 0.0218 m" in done.stdout
    profile = read_profile(tmp_path / "p.csv")
    assert profile["x_lo"].min() == pytest.approx(-0.025) and profile["x_hi"].max() == pytest.approx(0.025)
    # an option overrides: half the depth, twice the volume fraction
    granval("stats", run, "--depth", "0.0109", "--out", tmp_path / "q.csv", check=True)
    half = read_profile(tmp_path / "q.csv")
    assert profile["beta"].max() > 0
    np.testing.assert_allclose(half["beta"], 2 * profile["beta"], rtol=1e-7)   # CSV: 9 digits


def test_stats_of_a_channel_run_average_over_its_window_from_its_start(appendix_ci, tmp_path):  # noqa: F811
    run = appendix_ci("channel_smooth.r1.numba-static.h5") / "channel_smooth.r1.numba-static.h5"
    done = granval("stats", run, "--out", tmp_path / "own.csv", check=True)
    assert "y_window from [statistics] y_window" in done.stdout and "slit_y from [statistics] slit_y" in done.stdout
    own = read_profile(tmp_path / "own.csv")
    granval("stats", run, "--y-window", "0.025", "0.045", "--t-start", "0.15", "--slit-y", "0",
            "--out", tmp_path / "given.csv", check=True)
    assert (tmp_path / "own.csv").read_text() == (tmp_path / "given.csv").read_text()
    assert own["y_lo"].iloc[0] == 0.025 and own["y_hi"].iloc[0] == 0.045 and "from t = 0.15 s" in done.stdout
    granval("stats", run, "--t-start", "0", "--out", tmp_path / "all.csv", check=True)
    assert read_profile(tmp_path / "all.csv")["n"].sum() > own["n"].sum()      # the start-up transient too


def test_run_accepts_with_settled_the_bed_it_saved_itself(hopper, tmp_path):
    folder, scene, run = hopper
    beds = list((folder / "states").glob("*.settled.h5"))
    assert len(beds) == 1
    again = tmp_path / "again.h5"
    granval("run", scene, "--preset", "tiny", "--settled", beds[0], "--out", again, "--quiet", check=True)
    a, b = read_trajectory(run, frames=[0]), read_trajectory(again, frames=[0])
    np.testing.assert_array_equal(a.position, b.position)    # the same bed, opened the same way
    other = tmp_path / "other.toml"
    # the settling's e ([settle] restitution; the material's would not change the bed, so not its key)
    other.write_text(scene.read_text().replace("restitution = 0.5", "restitution = 0.4", 1))
    one_line_error(granval("run", other, "--preset", "tiny", "--settled", beds[0], "--out", tmp_path / "x.h5"),
                   str(beds[0]), "belongs to another scene")


def test_unreadable_runs_beds_and_csvs_are_named_in_one_line(hopper, tmp_path):
    _, scene, run = hopper
    text = tmp_path / "notes.h5"
    text.write_text("not HDF5")
    missing = tmp_path / "missing.h5"
    for command in ("stats", "drain", "snapshot"):
        extra = ["--out", tmp_path / "x.png"] if command == "snapshot" else []
        one_line_error(granval(command, text, *extra), str(text), "not an HDF5 file", "file signature not found")
        one_line_error(granval(command, missing, *extra), str(missing), "no such")
    one_line_error(granval("run", scene, "--preset", "tiny", "--settled", text, "--out", tmp_path / "r.h5"),
                   str(text), "not a settled bed")
    one_line_error(granval("run", scene, "--preset", "tiny", "--settled", run, "--out", tmp_path / "r.h5"),
                   str(run), "not a settled bed", "no position")
    csv = tmp_path / "accuracy.csv"
    csv.write_text("case,k_n\na,1\n")
    one_line_error(granval("accuracy", "--from-csv", csv, "--out-dir", tmp_path), str(csv), "no column 'N'")
    from granval.studies.accuracy import RAW_COLUMNS
    csv.write_text(",".join(RAW_COLUMNS) + "\n" + ",".join(["a"] * len(RAW_COLUMNS)) + "\n")
    one_line_error(granval("accuracy", "--from-csv", csv, "--out-dir", tmp_path), str(csv), "line 2",
                   "is not a number")
    done = subprocess.run([sys.executable, "-m", "granval.reports.pipeline", "stats", text, "--out",
                           tmp_path / "s.json"], capture_output=True, text=True)
    one_line_error(done, str(text), "not an HDF5 file")


def test_one_command_line_the_pipeline_steps_are_granval_subcommands(appendix_ci, hopper, tmp_path):  # noqa: F811
    """`granval stats --json` is the pipeline's statistics step (the same file); a run without a box along z is
    refused in one line (the steps as subcommands: the next test)."""
    import json

    run = appendix_ci("channel_smooth.r1.numba-static.h5") / "channel_smooth.r1.numba-static.h5"
    granval("stats", run, "--preset", "ci", "--json", tmp_path / "a.json", check=True)
    subprocess.run([sys.executable, "-m", "granval.reports.pipeline", "stats", run, "--preset", "ci", "--out",
                    tmp_path / "b.json"], check=True, capture_output=True)
    a, b = (json.loads((tmp_path / f"{k}.json").read_text()) for k in "ab")
    assert a == b and a["estimates"]
    one_line_error(granval("stats", hopper[2], "--json", tmp_path / "c.json"), "no box along z")


def test_every_pipeline_step_is_a_granval_subcommand_and_the_makefile_calls_granval(tmp_path):
    """Every step of the pipeline is a `granval` subcommand, and the Makefile calls them through `granval`, not
    through a second command line; a missing input is one line (no run needed: the fast tier has it)."""
    from granval.cli import main
    steps = ("figure", "verdicts", "agreement", "report", "pdf", "curtain-stats", "curtain-figure", "curtain-report",
             "soft-stats", "soft-errors", "section43-figure")
    for step in steps:
        with pytest.raises(SystemExit) as done:
            main([step, "--help"])
        assert done.value.code == 0, step
    makefile = (ROOT / "Makefile").read_text()
    assert "granval.reports.pipeline" not in makefile and "PIPELINE := $(GRANVAL)" in makefile
    one_line_error(granval("figure", "matrix", tmp_path / "missing.json", "--out", tmp_path / "f.png"),
                   "missing.json")
