"""LIGGGHTS runs resume: with a checkpoint cadence `granval run --engine liggghts` runs in segments with a
restart file after each; killed with SIGKILL and run again, it continues from the last restart and writes the
trajectory of the uninterrupted run (like-for-like, 1e-8 per frame; on one rank it is bit for bit).

What LIGGGHTS' restart keeps: atoms (x, v, omega, radius, density, type, image, id, the step) and the per-atom
contact history of pairs and walls, which the bed below loads at every restart (frictional beads resting on a
floor with tangential springs). What it loses: the forces and the neighbour list (recomputed at the setup that
starts every segment, interrupted or not), the dump (a new part per resume) and every fix's settings (the deck
defines them again).
"""
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from granval.trajectory import read_trajectory
from test_robust_resume import bed

DURATION = 0.04
FIELDS = ("position", "velocity", "angular_velocity", "image")


def command(scene, out, *extra):
    return [sys.executable, "-m", "granval.cli", "run", str(scene), "--engine", "liggghts", "--out", str(out),
            "--quiet", "--checkpoint-frames", "4", *extra]


def per_frame_difference(a, b) -> float:
    """The largest difference of any frame, relative to that frame's largest value (like-for-like)."""
    worst = 0.0
    for name in ("position", "velocity", "angular_velocity"):
        x, y = getattr(a, name), getattr(b, name)
        scale = np.abs(y).reshape(len(y), -1).max(axis=1)
        scale = np.where(scale > 0, scale, 1.0)     # (no spin at frame 0: an absolute difference there)
        worst = max(worst, float((np.abs(x - y).reshape(len(x), -1).max(axis=1) / scale).max()))
    return worst


def liggghts_alive_in(folder: Path) -> bool:
    for proc in Path("/proc").iterdir():
        try:
            if proc.name.isdigit() and Path(os.readlink(proc / "cwd")) == folder:
                return True
        except OSError:
            continue
    return False


def killed_mid_way(scene, out):
    """Start the run, SIGKILL granval (only its Python process) once a restart file exists."""
    folder = out.with_name(out.name + ".liggghts")
    proc = subprocess.Popen(command(scene, out), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    t0 = time.monotonic()
    while not list(folder.glob("restart.[0-9]*")):
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() - t0 < 120, "no restart file appeared"
        time.sleep(0.01)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    t0 = time.monotonic()
    while liggghts_alive_in(folder.resolve()):   # LIGGGHTS dies with granval (PR_SET_PDEATHSIG)
        assert time.monotonic() - t0 < 10, "LIGGGHTS outlived granval"
        time.sleep(0.05)
    return folder


def test_a_killed_liggghts_run_resumes_to_the_uninterrupted_trajectory(liggghts, tmp_path):
    scene = tmp_path / "bed.toml"
    scene.write_text(bed(DURATION))
    reference = tmp_path / "reference.h5"
    done = subprocess.run(command(scene, reference), capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert not (tmp_path / "reference.h5.liggghts").exists()   # the folder goes once the run is converted

    out = tmp_path / "bed.h5"
    folder = killed_mid_way(scene, out)
    assert not out.exists()
    step = int(next(folder.glob("restart.[0-9]*")).name.split(".")[1])
    assert list(folder.glob("frames.0.dump"))
    again = subprocess.run(command(scene, out), capture_output=True, text=True, timeout=300)
    assert again.returncode == 0, again.stderr
    assert "Traceback" not in again.stderr
    assert "resuming the LIGGGHTS run from" in again.stdout, again.stdout
    a, b = read_trajectory(reference), read_trajectory(out)
    assert np.array_equal(a.step, b.step) and step in b.step
    assert per_frame_difference(b, a) <= 1e-8
    assert np.array_equal(a.image, b.image)
    spinning = (np.linalg.norm(b.angular_velocity[-1], axis=1) > 1.0).sum()
    assert spinning > 50   # the tangential springs are at work (friction), so the history matters
    assert not folder.exists()

    # a changed scene starts over; so does --fresh
    killed_mid_way(scene, out)
    scene.write_text(bed(DURATION).replace("restitution = 0.7", "restitution = 0.75"))
    changed = subprocess.run(command(scene, out), capture_output=True, text=True, timeout=300)
    assert changed.returncode == 0, changed.stderr
    assert "the scene changed); starting over" in changed.stdout and "resuming" not in changed.stdout
    assert per_frame_difference(read_trajectory(out), a) > 1e-6
    scene.write_text(bed(DURATION))
    killed_mid_way(scene, out)
    fresh = subprocess.run(command(scene, out, "--fresh"), capture_output=True, text=True, timeout=300)
    assert fresh.returncode == 0 and "resuming" not in fresh.stdout, fresh.stdout
    assert per_frame_difference(read_trajectory(out), a) == 0.0
