"""A damaged file is named, whatever is damaged: an object header of a run, a bed or a checkpoint overwritten, and
every command that reads it answers in one line naming the file (exit 2; a checkpoint: set aside in one warning
line and the run starts over), never with a traceback. The Fletcher-32 chunk checks cover data, not headers."""
import contextlib
import io
import zipfile

import h5py
import numpy as np
import pytest

from granval import cli
from granval.integrity import DamagedFile
from granval.protocol.bed import load_state, save_state
from granval.scene import load_scene
from granval.solver import checkpoint as ckpt
from granval.solver.engine import build_model, initial_state, run_scene
from test_robust_claim import four_beads
from test_robust_damaged import a_state, small_bed_scene


def object_headers(path) -> list[tuple[str, int]]:
    """(name, address of its object header) of every object of an HDF5 file, the root included, but ParaView's
    per-frame views under /xdmf (virtual datasets no granval reader opens: `check_objects` opens their groups)."""
    found = []
    with h5py.File(path, "r") as f:
        found.append(("/", h5py.h5o.get_info(f.id).addr))
        f.visititems(lambda name, obj: found.append((name, h5py.h5o.get_info(obj.id).addr)))
    return [(n, a) for n, a in found if not (n.startswith("xdmf/") and n.count("/") > 1)]


def damaged(good: bytes, address: int, width: int) -> bytes:
    data = bytearray(good)
    data[address:address + width] = b"\xff" * width
    return bytes(data)


def call(argv) -> tuple[object, str]:
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            code = cli.main(argv)
        except SystemExit as exit_:
            code = exit_.code
    return code, err.getvalue()


@pytest.fixture(scope="module")
def a_run(tmp_path_factory):
    folder = tmp_path_factory.mktemp("run")
    scene = load_scene(four_beads(folder, duration=0.01))
    out = folder / "good.h5"
    run_scene(scene, out, progress=False, say=lambda *a: None)
    return out


@pytest.mark.parametrize("command", [["stats", "{run}", "--y-window", "0", "1", "--out", "{folder}/p.csv"],
                                     ["stats", "{run}", "--json", "{folder}/s.json"],
                                     ["snapshot", "{run}", "--out", "{folder}/s.png"],
                                     ["drain", "{run}", "--out-dir", "{folder}"]],
                         ids=["stats", "stats-json", "snapshot", "drain"])
def test_a_damaged_header_in_a_run_is_one_line_from_every_command(a_run, tmp_path, command):
    good = a_run.read_bytes()
    run = tmp_path / "run.h5"
    headers = object_headers(a_run)
    assert len(headers) > 40 and {"particles/all/position/value", "xdmf/position", "/"} <= {n for n, _ in headers}
    for name, address in headers:
        for width in (16, 64):
            run.write_bytes(damaged(good, address, width))
            code, err = call([part.format(run=run, folder=tmp_path) for part in command])
            lines = err.strip().splitlines()
            assert code == 2 and len(lines) == 1, (name, width, err)
            assert lines[0].startswith(f"granval: error: {run}: "), (name, width, err)


def test_a_damaged_header_in_a_bed_is_one_line(tmp_path):
    bed = tmp_path / "given.settled.h5"
    save_state(bed, a_state(), dict(scene="x", preset="", key="0"))
    good = bed.read_bytes()
    scene = tmp_path / "drop.toml"
    scene.write_text(small_bed_scene())
    headers = object_headers(bed)
    assert {n for n, _ in headers} >= {"/", "position", "velocity", "angular_velocity", "radius", "fixed"}
    for name, address in headers:
        bed.write_bytes(damaged(good, address, 16))
        with pytest.raises(DamagedFile, match=str(bed)):
            load_state(bed)
        code, err = call(["run", str(scene), "--settled", str(bed), "--out", str(tmp_path / "r.h5"), "--quiet"])
        lines = err.strip().splitlines()
        assert code == 2 and len(lines) == 1 and lines[0].startswith("granval: error: ") and str(bed) in lines[0], \
            (name, err)
        assert not list(tmp_path.glob("r.h5*"))


def test_a_damaged_checkpoint_is_named_and_set_aside(tmp_path, a_run):
    """Each member header of the checkpoint's archive damaged (local headers and the central directory): the
    reader names it (DamagedFile), and `granval run` sets it aside in one warning line and starts over."""
    scene_path = four_beads(tmp_path, duration=0.01)
    scene = load_scene(scene_path)
    model = build_model(scene)
    state = initial_state(model)
    path = tmp_path / "R.h5.checkpoint"
    ckpt.save_checkpoint(path, dict(frames=1), state)
    good = path.read_bytes()
    with zipfile.ZipFile(path) as z:
        offsets = [info.header_offset for info in z.infolist()]
    offsets.append(good.rfind(b"PK\x01\x02"))           # the central directory
    assert len(offsets) >= 12
    for offset in offsets:
        path.write_bytes(damaged(good, offset, 16))
        with pytest.raises(DamagedFile):
            ckpt.load_checkpoint(path)
    import subprocess
    import sys
    done = subprocess.run([sys.executable, "-m", "granval.cli", "run", str(scene_path), "--out",
                           str(tmp_path / "R.h5"), "--quiet"], capture_output=True, text=True, timeout=300)
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 0 and len(lines) == 1, done.stderr
    assert f"{path} is damaged" in lines[0] and "moved aside" in lines[0] and "starts over" in lines[0]
    assert (tmp_path / "R.h5.checkpoint.corrupt").exists()


def test_a_checkpoint_whose_shapes_do_not_fit_is_refused(tmp_path):
    scene = load_scene(four_beads(tmp_path, duration=0.01))
    model = build_model(scene)
    state = initial_state(model)
    arrays = {name: getattr(state, name) for name in ckpt.STATE_ARRAYS}
    arrays.update(zip(ckpt.NBR_ARRAYS, state.nbr))
    meta = dict(step=0, rebuilds=0)
    ckpt.restore_state(initial_state(model), dict(arrays), meta)      # its own arrays fit
    for name, bad in (("x", np.zeros((5, 3))), ("v", np.zeros((4, 3), np.float32)), ("nbr_start", np.zeros(2, int))):
        with pytest.raises(ValueError, match=f"its array {name} is"):
            ckpt.restore_state(initial_state(model), dict(arrays, **{name: bad}), meta)
