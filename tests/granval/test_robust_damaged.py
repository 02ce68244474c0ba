"""Damaged or foreign files are detected and never fatal: settled beds (states/ or --settled) and trajectories
read by `granval stats`; a full disk (a file-size limit) ends with one line and loses nothing written before."""
import os
import subprocess
import sys

import h5py
import numpy as np
import pytest

from granval.integrity import DamagedFile
from granval.protocol import prepare
from granval.protocol.bed import check_bed, load_state, save_state, settled_state_path
from granval.scene import SceneError, parse_scene
from scene_text import scene_toml

R = 0.0015


def small_bed_scene(extra="") -> str:
    """Eight frictionless beads dropping onto the temporary floor of a [settle] stage (a few ms to rest)."""
    particles = [dict(position=(0.004 * (k % 4) + 0.002, 0.0017 + 0.0031 * (k // 4), 0.002)) for k in range(8)]
    text = scene_toml(particles=particles, planes=[((0, -0.001, 0), (0, 1, 0))], gravity=(0, -9.81, 0),
                      friction=0.0, tangential="none", restitution=0.5, duration=2e-3, output_interval=1e-3)
    return text + "[settle]\nduration = 0.05\nrest_speed = 0.05\nfloor_y = 0.0\n" + extra


def a_state(n=8, seed=0):
    rng = np.random.default_rng(seed)
    return dict(position=rng.uniform(0, 0.01, (n, 3)), velocity=np.zeros((n, 3)), angular_velocity=np.zeros((n, 3)),
                radius=np.full(n, R), fixed=np.zeros(n, bool), time=0.01, max_speed=1e-3, rested=True)


def test_beds_carry_a_checksum_and_are_checked_structurally(tmp_path):
    path = tmp_path / "bed.settled.h5"
    save_state(path, a_state(), dict(scene="text", preset="ci"))
    back = load_state(path)
    assert np.array_equal(back["position"], a_state()["position"]) and back["attrs"]["preset"] == "ci"
    good = path.read_bytes()
    with h5py.File(path, "r") as f:
        offset = f["position"].id.get_offset()           # the position data's bytes in the file
    broken = {"truncated": good[: len(good) // 2], "empty": b"", "not HDF5": b"a text file\n" * 40,
              "bit flip in the positions": good[:offset + 5] + bytes([good[offset + 5] ^ 0x01]) + good[offset + 6:]}
    for name, content in broken.items():
        path.write_bytes(content)
        with pytest.raises(DamagedFile, match=str(path)):
            load_state(path)
    with h5py.File(path, "w") as f:                      # the right names, shapes that do not fit
        for key in ("position", "velocity", "angular_velocity"):
            f[key] = np.zeros((4, 3))
        f["radius"], f["fixed"] = np.zeros(5), np.zeros(5)
        f.attrs.update(time=0.0, max_speed=0.0, rested=True)
    with pytest.raises(DamagedFile, match="do not fit together"):
        load_state(path)


def test_a_damaged_or_foreign_bed_under_states_is_settled_again(tmp_path):
    scene = parse_scene(small_bed_scene(), "drop.toml")
    folder = tmp_path / "states"
    messages = []
    opened, info = prepare(scene, folder, log=messages.append)
    path = settled_state_path(scene, folder)
    reference = load_state(path)["position"]
    assert np.array_equal(opened.particles.position, reference)

    for damage in ("truncate", "foreign"):
        if damage == "truncate":
            path.write_bytes(path.read_bytes()[:900])
        else:                                             # another scene's bed under this name
            save_state(path, a_state(n=8, seed=3), dict(scene="another scene", preset=""))
        with pytest.warns(UserWarning, match=rf"{path.name} is damaged .*moved aside to {path.name}.corrupt; "
                                             "settling the bed again"):
            again, _ = prepare(scene, folder, log=messages.append)
        assert (folder / (path.name + ".corrupt")).exists()
        assert np.array_equal(again.particles.position, reference)   # the same bed, settled again


def test_a_bed_that_cannot_be_written_is_one_line_and_leaves_nothing(tmp_path):
    """granval run settling a bed under a 1500-byte file-size limit: one line naming the bed, no partial file
    (the bed is built in memory and written with plain I/O; the kernels were compiled by the test above)."""
    from test_robust_resume import file_size_limit
    scene = tmp_path / "drop.toml"
    scene.write_text(small_bed_scene())
    done = subprocess.run([sys.executable, "-m", "granval.cli", "run", str(scene), "--out", str(tmp_path / "r.h5"),
                           "--quiet"], capture_output=True, text=True, preexec_fn=file_size_limit(1500))
    assert done.returncode == 2 and "Traceback" not in done.stderr, done.stderr
    assert len(done.stderr.strip().splitlines()) == 1 and ".settled.h5" in done.stderr, done.stderr
    assert "file-size limit" in done.stderr
    assert not list((tmp_path / "states").iterdir()) and not list(tmp_path.glob("r.h5*"))


def test_check_room_refuses_before_a_file_is_begun(tmp_path):
    code = ("import resource; resource.setrlimit(resource.RLIMIT_FSIZE, (10000, 10000));"
            "from granval.integrity import check_room; check_room(__import__('pathlib').Path('x.h5'), 5000);"
            "check_room(__import__('pathlib').Path('x.h5'), 20000)")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path)
    assert done.returncode == 1 and "OSError: [Errno 27] File too large: about 2e+04 bytes needed, the file-size " \
        "limit is 10000 bytes: 'x.h5'" in done.stderr, done.stderr


def cli(*args, **kw):
    return subprocess.run([sys.executable, "-m", "granval.cli", *args], capture_output=True, text=True, **kw)


@pytest.mark.parametrize("content", [b"", b"\x89HDF\r\n\x1a\n" + b"\x00" * 100, None], ids=["empty", "cut", "foreign"])
def test_a_damaged_bed_given_with_settled_is_refused_naming_it(tmp_path, content):
    scene = tmp_path / "drop.toml"
    scene.write_text(small_bed_scene())
    bed = tmp_path / "given.settled.h5"
    if content is None:
        save_state(bed, a_state(n=3), dict(scene="x", preset="", key="0"))
    else:
        bed.write_bytes(content)
    done = cli("run", str(scene), "--settled", str(bed), "--out", str(tmp_path / "r.h5"), "--quiet")
    assert done.returncode == 2 and "Traceback" not in done.stderr, done.stderr
    assert done.stderr.startswith("granval: error: ") and f"{bed}: " in done.stderr, done.stderr
    assert len(done.stderr.splitlines()) == 1
    assert bed.exists() and not list(tmp_path.glob("r.h5*"))


def test_stats_on_a_damaged_trajectory_is_one_line(tmp_path):
    run = tmp_path / "run.h5"
    for content in (b"", b"\x89HDF\r\n\x1a\n" + os.urandom(3000), b"plain text"):
        run.write_bytes(content)
        done = cli("stats", str(run), "--y-window", "0", "1")
        assert done.returncode == 2 and "Traceback" not in done.stderr, done.stderr
        assert done.stderr.startswith(f"granval: error: {run}: ") and len(done.stderr.splitlines()) == 1
    with h5py.File(run, "w") as f:                 # an HDF5 file, marked complete, that is no trajectory
        f.attrs["complete"] = True
        f["particles/all/position/value"] = np.zeros((2, 3))
    done = cli("stats", str(run), "--y-window", "0", "1")
    assert done.returncode == 2 and "Traceback" not in done.stderr, done.stderr
    assert "not a granval run" in done.stderr


def test_a_profile_that_cannot_be_written_leaves_the_earlier_one(tmp_path):
    """granval stats under a 2 kB file-size limit (SIGXFSZ ignored): one line, the earlier CSV as it was, no
    half-written file."""
    from test_comparison_cli import falling_lanes
    from test_robust_resume import file_size_limit
    run = falling_lanes(tmp_path / "RUN.h5")
    out = tmp_path / "profiles.csv"
    out.write_text("an earlier, complete profile\n")
    done = subprocess.run([sys.executable, "-m", "granval.cli", "stats", str(run), "--out", str(out), "--y-window",
                           "0.0", "0.1"], capture_output=True, text=True, preexec_fn=file_size_limit(200))
    assert done.returncode == 2 and "Traceback" not in done.stderr, done.stderr
    assert len(done.stderr.strip().splitlines()) == 1 and "file-size limit" in done.stderr, done.stderr
    assert out.read_text() == "an earlier, complete profile\n"
    assert not [p.name for p in tmp_path.iterdir() if "partial" in p.name]
