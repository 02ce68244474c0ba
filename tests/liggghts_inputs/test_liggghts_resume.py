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
from clusters import bed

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


def test_a_restart_keeps_the_contact_history_of_mesh_walls(liggghts, tmp_path):
    """Frictional beads thrown onto a mesh floor (a plane segment as STL): the deck run by hand in
    segments, then resumed by hand from its last restart; the resumed frames are the uninterrupted ones bit
    for bit, with beads touching the mesh at the restart step (so its springs were carried)."""
    from granval.liggghts_inputs.render import render_scene
    from granval.liggghts_inputs.runner import read_dump_frames
    from granval.scene import parse_scene
    from scene_text import scene_toml
    R, n = 0.0015, 60
    rng = np.random.default_rng(2)
    length, depth = 5 * 2.4 * R, 4 * 2.4 * R
    beads = [dict(position=((k % 5 + 0.5) * 2.4 * R, 1.2 * R + (k // 20) * 2.4 * R,
                            ((k // 5) % 4 + 0.5) * 2.4 * R), velocity=rng.normal(0, 0.1, 3),
                  radius=R * rng.uniform(0.9, 1.0)) for k in range(n)]
    scene = parse_scene(scene_toml(
        particles=beads, segments=[((0, 0, 0), (length, 0, 0), (0, 0, depth))],
        box=((0, -0.002, 0), (length, 1.0, depth), (True, False, True)), gravity=(0, -9.81, 0), restitution=0.7,
        friction=0.3, tangential="history", variant="liggghts", duration=0.04, output_interval=1e-3))
    rendered = render_scene(scene, tmp_path, segment_frames=8)
    run = ["liggghts", "-in", "explicit.in"]
    first = subprocess.run(run + ["-var", "dump_file", "frames.0.dump"], cwd=tmp_path, capture_output=True)
    assert first.returncode == 0
    (step,) = [int(p.name.split(".")[1]) for p in tmp_path.glob("restart.[0-9]*")]   # only the last one is kept
    resumed = subprocess.run(run + ["-var", "dump_file", "frames.resumed.dump", "-var", "resume", "1", "-var",
                                    "restart_file", f"restart.{step}", "-var", "first_segment",
                                    str(step // rendered.segment_steps + 1)], cwd=tmp_path, capture_output=True)
    assert resumed.returncode == 0
    whole = dict(read_dump_frames(tmp_path / "frames.0.dump", n))
    again = dict(read_dump_frames(tmp_path / "frames.resumed.dump", n))
    assert min(again) == step and max(again) == max(whole) and len(again) > 3
    for s, rows in again.items():
        assert np.array_equal(rows[:, 7:13], whole[s][:, 7:13]), s   # velocities and spins, bit for bit
    gap = whole[step][:, 2] - scene.particles.radius                 # height above the mesh floor y = 0
    assert (gap < 0).sum() >= 1   # beads pressed into the mesh at the restart step


def test_liggghts_under_a_file_size_limit_ends_in_one_line_and_keeps_the_earlier_run(liggghts, tmp_path):
    from test_robust_resume import file_size_limit
    scene, out = tmp_path / "bed.toml", tmp_path / "bed.h5"
    scene.write_text(bed(DURATION))
    out.write_bytes(b"an earlier run")
    done = subprocess.run(command(scene, out), capture_output=True, text=True, timeout=300,
                          preexec_fn=file_size_limit(1_000_000))
    assert done.returncode == 2 and "Traceback" not in done.stderr, done.stderr
    assert len(done.stderr.strip().splitlines()) == 1 and "file-size limit" in done.stderr, done.stderr
    assert out.read_bytes() == b"an earlier run"
