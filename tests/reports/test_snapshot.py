"""granval snapshot: the scene of a run as a picture (side and top view, beads to scale coloured by speed, fixed
beads grey, geometry outlined), a strip of frames, and both in the Appendix A report."""
import subprocess
import sys

import numpy as np
import pytest
from matplotlib.colors import to_rgb
from matplotlib.image import imread
from matplotlib import colormaps

from appendix_ci import appendix_ci  # noqa: F401  (the session fixture)
from granval.reports.html import _scene_pictures
from granval.reports.snapshot import COLOURS, FIXED_GREY
from granval.trajectory import TrajectoryWriter


def share(png, colour, tol=0.03):
    """Fraction of the picture's pixels within `tol` of `colour` (RGB)."""
    image = imread(png)[..., :3]
    return float((np.abs(image - np.array(to_rgb(colour))).max(axis=2) < tol).mean())


def granval(*args):
    return subprocess.run([sys.executable, "-m", "granval.cli", *args], capture_output=True, text=True, timeout=120)


@pytest.fixture
def three_beads(tmp_path):
    """A hand-made run: a fast bead, a bead at rest and a fixed bead, large in a small box, no scene."""
    out = tmp_path / "beads.h5"
    w = TrajectoryWriter(out, radius=[0.004, 0.004, 0.004], mass=[1.0, 1.0, 1.0], fixed=[False, False, True],
                         box_lo=[0.0, 0.0, 0.0], box_hi=[0.03, 0.03, 0.01], periodic=[False] * 3, attrs={})
    x = np.array([[0.006, 0.006, 0.005], [0.024, 0.006, 0.005], [0.015, 0.022, 0.005]])
    v = np.array([[2.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    for k in range(3):
        w.append(k, 0.01 * k, position=x, image=np.zeros((3, 3)), velocity=v, angular_velocity=0 * v,
                 kinetic_energy=2.0)
    w.close()
    return out


def test_beads_are_coloured_by_speed_and_fixed_ones_grey(three_beads, tmp_path):
    done = granval("snapshot", str(three_beads), "--frame", "1", "--out", str(tmp_path / "b.png"))
    assert done.returncode == 0, done.stderr
    png = tmp_path / "b.png"
    fast, rest = colormaps["viridis"](1.0)[:3], colormaps["viridis"](0.0)[:3]
    # each bead is a disc of radius 4 mm in both views: a few per cent of the picture each
    for colour in (fast, rest, FIXED_GREY):
        assert share(png, colour) > 0.003, colour
    assert share(png, COLOURS["slit"]) == 0.0    # no scene: no slit drawn


def test_bad_frames_and_files_are_refused_in_one_line(three_beads, tmp_path):
    done = granval("snapshot", str(three_beads), "--frame", "3", "--out", str(tmp_path / "b.png"))
    assert done.returncode == 2 and "frame 3 does not exist (the run has 3 frames" in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1 and not (tmp_path / "b.png").exists()
    text = tmp_path / "notes.h5"
    text.write_text("not a run")
    done = granval("snapshot", str(text), "--out", str(tmp_path / "c.png"))
    assert done.returncode == 2 and len(done.stderr.strip().splitlines()) == 1
    assert f"{text}: not a run: not an HDF5 file" in done.stderr and "Traceback" not in done.stderr


def test_the_pipeline_pictures_each_case_and_the_report_shows_them(appendix_ci):  # noqa: F811
    folder = appendix_ci("figures/scene-channel_rough.png", "figures/frames-channel_rough.png")
    scene, strip = folder / "figures/scene-channel_rough.png", folder / "figures/frames-channel_rough.png"
    assert share(scene, FIXED_GREY) > 0.01             # the rough walls' fixed beads
    assert share(scene, COLOURS["slit"]) > 1e-4         # the slit between the plates
    for colour in (COLOURS["drag"], COLOURS["window"], COLOURS["plate"]):
        assert share(scene, colour, tol=0.08) > 1e-4, colour
    assert imread(strip).shape[1] > 1.5 * imread(strip).shape[0]   # six frames side by side
    html = _scene_pictures([scene, strip])
    assert "<h2>The scenes</h2>" in html and html.count('src="data:image/png;base64,') == 2
    assert "channel_rough" in html
