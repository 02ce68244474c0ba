"""The [time] section fuzzed (output_interval, duration, dt, steps_per_collision, integrator): `granval plan` and
the checks `granval run` makes before it starts either refuse the scene in one line or plan it within the bounds:
dt within 10x of tau/N (or [time] dt) and under the stability limit, whole frames of whole steps, the output
within the free disk, a finite time."""
import contextlib
import io
import math
import os
from pathlib import Path

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from granval import cli
from granval.limits import SMALL_DT_FACTOR, output_files, small_dt
from granval.physics import time_step
from granval.scene import load_scene
from granval.studies.cost import run_seconds
from test_robust_claim import four_beads

FREE = 2e9      # the disk the checks see (GRANVAL_DISK_FREE): some scenes' output does not fit it


def log_uniform(lo, hi):
    return st.floats(math.log10(lo), math.log10(hi)).map(lambda e: float(f"{10 ** e:.6g}"))


seconds = st.one_of(log_uniform(1e-14, 10.0), st.sampled_from([0.0, -1e-3, 1e-12, 1e-2]))
time_tables = st.fixed_dictionaries({
    "output_interval": seconds,
    "duration": st.one_of(log_uniform(1e-7, 1e3), st.sampled_from([0.0, -1.0])),
    "dt": st.one_of(st.none(), log_uniform(1e-12, 1e-3)),
    "steps_per_collision": st.one_of(log_uniform(1.0, 1e5), st.sampled_from([4.0, 50.0, 3.0])),
    "integrator": st.sampled_from(["verlet", "rk2", "euler"]),
})


def scene_with(folder: Path, time: dict) -> Path:
    path = four_beads(folder)
    text = path.read_text()
    start = text.index("[time]")
    end = text.index("[", start + 1)
    table = "[time]\n" + "".join(f"{key} = {value!r}\n" if not isinstance(value, str) else f'{key} = "{value}"\n'
                                 for key, value in time.items() if value is not None)
    path.write_text(text[:start] + table + text[end:])
    return path


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(time=time_tables)
def test_every_time_table_is_refused_in_one_line_or_planned_within_the_bounds(tmp_path, time):
    path = scene_with(tmp_path, time)
    err, out = io.StringIO(), io.StringIO()
    os.environ["GRANVAL_DISK_FREE"] = str(int(FREE))
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
            try:
                code = cli.main(["plan", str(path), "--threads", "1"])
            except SystemExit as exit_:
                code = exit_.code
    finally:
        del os.environ["GRANVAL_DISK_FREE"]
    lines = [line for line in err.getvalue().splitlines() if line.strip()]
    if code != 0:
        assert code == 2 and len(lines) == 1 and lines[0].startswith("granval: error: "), (time, err.getvalue())
        assert "Traceback" not in err.getvalue()
        return
    # planned: within the bounds the run would be held to
    scene = load_scene(path)
    ts = time_step(scene)
    wanted = scene.time.dt if scene.time.dt is not None else ts.collision_time / scene.time.steps_per_collision
    assert small_dt(scene) is None and ts.dt * SMALL_DT_FACTOR * (1 + 1e-9) >= wanted
    assert ts.dt <= wanted * (1 + 1e-9)
    if scene.time.dt is not None or scene.time.integrator == "verlet":
        assert ts.dt <= ts.stability_limit * (1 + 1e-9)
    assert math.isclose(ts.dt * ts.steps_per_frame, scene.time.output_interval, rel_tol=1e-9)
    assert ts.total_steps == ts.frames * ts.steps_per_frame
    assert sum(size for _, size in output_files(scene, Path("RUN.h5"))) <= FREE
    seconds_planned = run_seconds(scene, engine="numba", threads=1)
    assert math.isfinite(seconds_planned) and seconds_planned > 0
    assert "output of a numba run: about" in out.getvalue() and " free here" in out.getvalue()


def test_the_typo_d_output_interval_is_refused_before_the_run(tmp_path):
    """The issue's scene: 4 beads, output_interval 1e-12 s (a typo for 1e-2): refused by plan and run before
    anything starts, naming output_interval, the frames and the bytes; --allow-small-dt then meets the disk."""
    import subprocess
    import sys
    path = scene_with(tmp_path, dict(output_interval=1e-12, duration=0.01, steps_per_collision=50.0,
                                     integrator="verlet"))
    for command in (["plan", str(path)], ["run", str(path), "--out", str(tmp_path / "R.h5"), "--quiet"]):
        done = subprocess.run([sys.executable, "-m", "granval.cli", *command], capture_output=True, text=True,
                              timeout=120)
        lines = done.stderr.strip().splitlines()
        assert done.returncode == 2 and len(lines) == 1, done.stderr
        assert "[time] output_interval = 1e-12 s" in lines[0] and "10000000000 frames" in lines[0]
        assert " TB of output" in lines[0] and "--allow-small-dt" in lines[0]
    assert not list(tmp_path.glob("R.h5*"))
    code_err = io.StringIO()
    with contextlib.redirect_stderr(code_err), contextlib.redirect_stdout(io.StringIO()):
        code = cli.main(["run", str(path), "--out", str(tmp_path / "R.h5"), "--quiet", "--allow-small-dt"])
    assert code == 2 and "the run writes about" in code_err.getvalue() and "--no-disk-check" in code_err.getvalue()
    assert len(code_err.getvalue().strip().splitlines()) == 1 and not list(tmp_path.glob("R.h5*"))


def test_the_output_estimate_covers_the_files_a_run_writes(tmp_path):
    """The bytes the check counts against the files a 4-bead run leaves and holds at its end: not less, and not
    more than twice."""
    from granval.solver.engine import run_scene
    path = four_beads(tmp_path, duration=0.05)
    scene = load_scene(path)
    out = tmp_path / "R.h5"
    run_scene(scene, out, progress=False, say=lambda *a: None, checkpoint_frames=10)
    estimate = dict((p.name, size) for p, size in output_files(scene, out))
    written = out.stat().st_size + out.with_suffix(".xdmf").stat().st_size
    assert written <= estimate["R.h5"] + estimate["R.xdmf"] <= 2 * written
    from granval.solver.checkpoint import FrameLog
    log = FrameLog(tmp_path / "x.frames", 4)
    log.close()
    assert estimate["R.h5.frames"] == (time_step(scene).frames + 1) * log.dtype.itemsize
