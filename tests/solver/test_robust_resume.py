"""Nothing lost: a run killed with SIGKILL resumes to the bitwise trajectory of an uninterrupted run; Ctrl-C
(SIGINT) checkpoints and exits 130; a changed scene invalidates the checkpoint; readers only ever see complete files.

All runs go through the CLI in a subprocess, as a user would run them.
"""
import os
import signal
import subprocess
import sys
import time

import h5py
import numpy as np
import pytest

from granval.trajectory import read_trajectory
from clusters import bed
from scene_text import scene_toml

R = 0.0015
FIELDS = ("step", "time", "position", "image", "velocity", "angular_velocity", "kinetic_energy")


DURATION = 0.08  # about 2 s of stepping at 16 M particle-steps/s, 80 frames


def command(scene, out, *extra):
    return [sys.executable, "-m", "granval.cli", "run", str(scene), "--out", str(out), "--quiet",
            "--checkpoint-frames", "4", *extra]


def start(scene, out):
    return subprocess.Popen(command(scene, out), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def wait_for(path, proc, timeout=120.0):
    """Until `path` exists (the first checkpoint); the run must still be going."""
    t0 = time.monotonic()
    while not path.exists():
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() - t0 < timeout, "no checkpoint appeared"
        time.sleep(0.02)


def killed_with_a_checkpoint(scene, out):
    """Start the run and SIGKILL it once its first checkpoint exists."""
    proc = start(scene, out)
    wait_for(out.with_name("bed.h5.checkpoint"), proc)
    proc.send_signal(signal.SIGKILL)
    proc.wait()


def arrays(path):
    traj = read_trajectory(path)
    return {name: getattr(traj, name) for name in FIELDS}


def assert_bitwise_equal(a, b):
    for name in FIELDS:
        assert a[name].dtype == b[name].dtype and a[name].shape == b[name].shape, name
        assert np.array_equal(a[name], b[name]), f"{name} differs"


def assert_nothing_readable_but_complete(folder):
    """Every HDF5 file a reader could open is complete (or refused as incomplete by read_trajectory)."""
    for path in folder.iterdir():
        if path.suffix == ".h5":
            with h5py.File(path, "r") as f:
                assert f.attrs.get("complete", False), path


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    folder = tmp_path_factory.mktemp("reference")
    scene = folder / "bed.toml"
    scene.write_text(bed(DURATION))
    done = subprocess.run(command(scene, folder / "bed.h5"), capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert "resuming" not in done.stdout
    assert sorted(p.name for p in folder.iterdir()) == ["bed.h5", "bed.toml", "bed.xdmf"]  # no checkpoint or log left
    return arrays(folder / "bed.h5")


def test_sigkill_then_rerun_resumes_to_the_same_trajectory(reference, tmp_path):
    scene, out = tmp_path / "bed.toml", tmp_path / "bed.h5"
    scene.write_text(bed(DURATION))
    proc = start(scene, out)
    wait_for(out.with_name("bed.h5.checkpoint"), proc)
    time.sleep(0.2)
    assert proc.poll() is None, "the run finished before it could be killed"
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert not out.exists()
    assert not out.with_name("bed.h5.partial").exists()
    assert_nothing_readable_but_complete(tmp_path)

    again = subprocess.run(command(scene, out), capture_output=True, text=True, timeout=300)
    assert again.returncode == 0, again.stderr
    assert "resuming" in again.stdout and "from checkpoint" in again.stdout
    assert_bitwise_equal(arrays(out), reference)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bed.h5", "bed.toml", "bed.xdmf"]


def test_sigint_checkpoints_and_exits_cleanly_then_resumes(reference, tmp_path):
    scene, out = tmp_path / "bed.toml", tmp_path / "bed.h5"
    scene.write_text(bed(DURATION))
    proc = start(scene, out)
    wait_for(out.with_name("bed.h5.checkpoint"), proc)
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr
    assert "checkpoint written" in stderr and "run the same command again" in stderr
    assert out.with_name("bed.h5.checkpoint").exists() and not out.exists()
    assert_nothing_readable_but_complete(tmp_path)

    again = subprocess.run(command(scene, out), capture_output=True, text=True, timeout=300)
    assert again.returncode == 0, again.stderr
    assert "resuming" in again.stdout
    assert_bitwise_equal(arrays(out), reference)


def test_a_changed_scene_invalidates_the_checkpoint_and_a_good_run_is_never_replaced(reference, tmp_path):
    scene, out = tmp_path / "bed.toml", tmp_path / "bed.h5"
    # a good earlier run under the final name, which an interrupted run must leave alone
    scene.write_text(bed(0.004))
    first = subprocess.run(command(scene, out), capture_output=True, text=True, timeout=300)
    assert first.returncode == 0, first.stderr
    earlier = out.read_bytes()

    scene.write_text(bed(DURATION))
    killed_with_a_checkpoint(scene, out)
    assert out.read_bytes() == earlier

    # the same scene with a shorter duration is another scene text: the checkpoint must not be used
    scene.write_text(bed(0.006))
    again = subprocess.run(command(scene, out), capture_output=True, text=True, timeout=300)
    assert again.returncode == 0, again.stderr
    assert "resuming" not in again.stdout
    assert "scene text changed" in again.stdout and "starting over" in again.stdout
    short = arrays(out)
    assert len(short["step"]) == 7
    # same dt and steps per frame: its frames are the reference's first ones, bit for bit
    assert_bitwise_equal(short, {name: value[:7] for name, value in reference.items()})


def test_fresh_ignores_a_checkpoint(reference, tmp_path):
    scene, out = tmp_path / "bed.toml", tmp_path / "bed.h5"
    scene.write_text(bed(DURATION))
    killed_with_a_checkpoint(scene, out)
    done = subprocess.run(command(scene, out, "--fresh") + ["--checkpoint-seconds", "0"], capture_output=True,
                          text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert "resuming" not in done.stdout and "starting over" in done.stdout
    assert_bitwise_equal(arrays(out), reference)


def truncate(path):
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


def flip_a_bit(path, where=0.6):
    data = bytearray(path.read_bytes())
    data[int(len(data) * where)] ^= 0x10
    path.write_bytes(bytes(data))


def test_a_truncated_checkpoint_is_moved_aside_and_the_run_starts_over(reference, tmp_path):
    """A checkpoint cut short (a full disk, a copy cut short) was a zipfile traceback; now one warning line,
    the file kept as .corrupt, and a run from the start that writes the uninterrupted trajectory."""
    scene, out = tmp_path / "bed.toml", tmp_path / "bed.h5"
    scene.write_text(bed(DURATION))
    killed_with_a_checkpoint(scene, out)
    truncate(out.with_name("bed.h5.checkpoint"))
    again = subprocess.run(command(scene, out), capture_output=True, text=True, timeout=300)
    assert again.returncode == 0, again.stderr
    assert "Traceback" not in again.stderr and "resuming" not in again.stdout
    warning = [line for line in again.stderr.splitlines() if "damaged" in line]
    assert len(warning) == 1 and warning[0].startswith("granval: warning: ")
    assert "moved aside to bed.h5.checkpoint.corrupt" in warning[0] and "starts over" in warning[0], warning
    assert out.with_name("bed.h5.checkpoint.corrupt").exists()
    assert_bitwise_equal(arrays(out), reference)


def test_checkpoints_and_frame_logs_carry_checksums(tmp_path):
    """Library level (no run): a truncated, bit-flipped or foreign checkpoint raises DamagedFile, never a
    zipfile or numpy error; a frame log whose records changed fails the CRC-32 the checkpoint stored."""
    from types import SimpleNamespace

    from granval.integrity import DamagedFile
    from granval.solver import checkpoint as ckpt
    n = 5
    state = SimpleNamespace(step=7, rebuilds=1, nbr=tuple(np.arange(3.0) for _ in ckpt.NBR_ARRAYS),
                            **{name: np.full((n, 3), float(k)) for k, name in enumerate(ckpt.STATE_ARRAYS)})
    good = tmp_path / "good.checkpoint"
    ckpt.save_checkpoint(good, dict(frames=2), state)
    meta, arrays_back = ckpt.load_checkpoint(good)
    assert meta["step"] == 7 and np.array_equal(arrays_back["v"], state.v)
    assert ckpt.load_checkpoint(tmp_path / "none") is None
    data = good.read_bytes()
    damaged = {"truncated": data[: len(data) // 2], "empty": b"", "foreign": b"PK not a checkpoint"}
    for k in range(0, len(data), max(1, len(data) // 40)):   # a bit flipped anywhere in the file
        flipped = bytearray(data)
        flipped[k] ^= 0x04
        damaged[f"bit {k}"] = bytes(flipped)
    refused = 0
    for name, content in damaged.items():
        path = tmp_path / "bad.checkpoint"
        path.write_bytes(content)
        try:
            read = ckpt.load_checkpoint(path)
        except DamagedFile:
            refused += 1
            continue
        # a flip in a field the archive does not depend on (a timestamp) leaves every value as it was
        assert name.startswith("bit") and read[0] == meta, name
        assert all(np.array_equal(read[1][key], value) for key, value in arrays_back.items()), name
    assert refused >= len(damaged) - 8, f"only {refused} of {len(damaged)} damaged files refused"

    log_path = tmp_path / "frames"
    log = ckpt.FrameLog(log_path, n)
    for step in range(3):
        log.append(step, 0.1 * step, 1.0, state.x, np.zeros((n, 3), np.int32), state.v, state.w)
    log.close()
    crc = ckpt.FrameLog(log_path, n, keep_frames=2, crc=None).crc
    ckpt.FrameLog(log_path, n, keep_frames=2, crc=crc).close()     # the same records: accepted
    flip_a_bit(log_path, where=0.2)
    with pytest.raises(ValueError, match="CRC-32"):
        ckpt.FrameLog(log_path, n, keep_frames=2, crc=crc)


def file_size_limit(limit):
    """preexec_fn: writes past `limit` bytes fail with EFBIG (a full disk, without root); SIGXFSZ ignored."""
    def apply():
        import resource
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    return apply


def test_a_full_disk_ends_with_one_line_and_keeps_the_earlier_output_and_the_checkpoint(reference, tmp_path):
    from granval.solver.checkpoint import load_checkpoint
    scene, out = tmp_path / "bed.toml", tmp_path / "bed.h5"
    scene.write_text(bed(0.004))
    assert subprocess.run(command(scene, out), capture_output=True, timeout=300).returncode == 0
    earlier = out.read_bytes()
    scene.write_text(bed(DURATION))
    # the frame log (25 kB a frame) hits 1 MB near frame 40, after checkpoints every 4 frames
    full = subprocess.run(command(scene, out), capture_output=True, text=True, timeout=300,
                          preexec_fn=file_size_limit(1_000_000))
    assert full.returncode == 2 and "Traceback" not in full.stderr, full.stderr
    lines = full.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"granval: error: writing {out} failed: "), lines
    assert "file-size limit" in lines[0] and "checkpoint is intact" in lines[0], lines[0]
    assert out.read_bytes() == earlier
    meta, _ = load_checkpoint(out.with_name("bed.h5.checkpoint"))   # whole: it loads, checksum and all
    assert 0 < meta["frames"] < 41
    again = subprocess.run(command(scene, out), capture_output=True, text=True, timeout=300)
    assert again.returncode == 0 and "resuming" in again.stdout, again.stderr
    assert_bitwise_equal(arrays(out), reference)


def test_a_finished_run_removes_what_a_killed_checkpoint_writer_left(tmp_path):
    """A run killed while saving its checkpoint leaves NAME.PID.partial behind (a race the SIGKILL test can hit);
    the checkpoint's removal (`integrity.remove_with_partials`, as run_scene does it) takes those of processes that no
    longer run, and only those."""
    import os
    import sys
    from granval.integrity import remove_with_partials
    from granval.solver.checkpoint import checkpoint_path
    ckpt = checkpoint_path(tmp_path / "bed.h5")
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    dead_pid = int(dead.stdout)
    ckpt.write_bytes(b"checkpoint")
    stale = ckpt.with_name(f"{ckpt.name}.{dead_pid}.partial")
    live = ckpt.with_name(f"{ckpt.name}.{os.getppid()}.partial")   # a running process's write in progress
    other = tmp_path / "other.h5.checkpoint.123.partial"            # another run's
    for path in (stale, live, other):
        path.write_bytes(b"half")
    remove_with_partials(ckpt)
    assert not ckpt.exists() and not stale.exists()
    assert live.exists() and other.exists()
