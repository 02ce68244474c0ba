"""The curtain's bed height above the slit (issue 40: the slab's bed beside the curtain hopper's H_c): the height
where the volume fraction over the hopper's open width, going up from the slit, falls below half the bed's bulk
value (comparison/curtain.py `bed_height`), on beds of known height; in a curtain run's statistics."""
from __future__ import annotations

import numpy as np
import pytest

from granval.comparison.curtain import bed_height, curtain_statistics, open_width

D = 1e-3                                   # synthetic beads: 1 mm
GEOMETRY = dict(half_width=9e-3, slit=3e-3, angle=60.0)
DEPTH = 3e-3
PLATES_TOP = (9e-3 - 1.5e-3) * np.tan(np.radians(60.0))    # 13 mm: the plates meet the side walls


def layered(height: float, *, bed=0.6, rain=0.1, top=40e-3) -> np.ndarray:
    """The centres of one frame's beads, layer by layer (1 D thick from the slit at y = 0): as many beads of one D
    in each layer as give the fraction `bed` of its open volume below `height` (a layer edge) and `rain` above."""
    volume = np.pi / 6 * D ** 3
    ys = []
    for k in range(int(round(top / D))):
        c = (k + 0.5) * D
        open_volume = float(open_width(c, **GEOMETRY)) * DEPTH * D
        n = int(round((bed if c < height else rain) * open_volume / volume))
        ys += [c] * n
    return np.array(ys)


def frames(*heights, n=None):
    """Frames of layered beds, padded to one bead count with beads far below the slit (the curtain)."""
    beds = [layered(h) for h in heights]
    n = n or max(len(b) for b in beds)
    y = np.full((len(beds), n), -0.05)
    for k, b in enumerate(beds):
        y[k, :len(b)] = b
    return y, np.full(n, np.pi / 6 * D ** 3)


def test_the_open_width_is_the_slit_at_the_slit_and_the_walls_above_the_plates():
    assert open_width(0.0, **GEOMETRY) == pytest.approx(3e-3)
    assert open_width(PLATES_TOP / 2, **GEOMETRY) == pytest.approx(3e-3 + (18e-3 - 3e-3) / 2)
    assert open_width([PLATES_TOP, 0.1], **GEOMETRY) == pytest.approx([18e-3, 18e-3])


@pytest.mark.parametrize("height", [30e-3, 8e-3])      # above the plates' top, and inside the hopper's V
def test_a_bed_of_known_height_reads_it_within_a_tenth_of_a_layer(height):
    y, volume = frames(height)
    bed = bed_height(y, volume, slit_y=0.0, y_top=40e-3, diameter=D, depth=DEPTH, **GEOMETRY)
    # 0.6 below the edge, 0.1 above: half the bulk (0.3) lies 0.6 of the way from the centre below to the one above
    assert bed["height"] == pytest.approx(height + 0.1 * D, abs=0.02 * D)
    assert bed["bulk_fraction"] == pytest.approx(0.6, rel=0.02) and bed["frames"] == 1
    assert bed["layer"] == pytest.approx(D) and bed["half"] == 0.5


def test_a_bed_in_the_v_needs_the_open_width_a_box_wide_fraction_would_put_it_at_the_slit():
    # the same beds over the side walls' 2W: the V's layers are below half the column's bulk at once
    y, volume = frames(8e-3)
    wide = dict(GEOMETRY, slit=18e-3)
    layered_bed = bed_height(y, volume, slit_y=0.0, y_top=40e-3, diameter=D, depth=DEPTH, **GEOMETRY)
    assert layered_bed["height"] > 7e-3
    assert bed_height(y, volume, slit_y=0.0, y_top=40e-3, diameter=D, depth=DEPTH, **wide)["height"] < 1e-3


def test_the_window_gives_the_mean_lowest_and_highest_frame_and_an_empty_bed_reads_half_a_layer():
    y, volume = frames(30e-3, 20e-3, 25e-3)
    bed = bed_height(y, volume, slit_y=0.0, y_top=40e-3, diameter=D, depth=DEPTH, **GEOMETRY)
    assert bed["height"] == pytest.approx(25e-3 + 0.1 * D, abs=0.02 * D)
    assert bed["height_low"] == pytest.approx(20e-3 + 0.1 * D, abs=0.02 * D)
    assert bed["height_high"] == pytest.approx(30e-3 + 0.1 * D, abs=0.02 * D) and bed["frames"] == 3
    # heights are above the slit wherever it stands
    shifted = bed_height(y + 0.01, volume, slit_y=0.01, y_top=0.05, diameter=D, depth=DEPTH, **GEOMETRY)
    assert shifted["height"] == pytest.approx(bed["height"], abs=1e-9)
    assert bed["empty_frames"] == 0
    # a frame whose bed has drained (its beads all below the slit) reads 0, and the window's lowest with it
    y[1] = -0.05
    drained = bed_height(y, volume, slit_y=0.0, y_top=40e-3, diameter=D, depth=DEPTH, **GEOMETRY)
    assert (drained["height_low"], drained["empty_frames"], drained["frames"]) == (0.0, 1, 3)
    assert drained["height"] == pytest.approx((30e-3 + 25e-3 + 0.2 * D) / 3, abs=0.02 * D)
    gone = bed_height(np.full((2, 50), -0.01), volume[:50], slit_y=0.0, y_top=40e-3, diameter=D, depth=DEPTH,
                      **GEOMETRY)
    assert (gone["height"], gone["empty_frames"]) == (0.0, 2)


def test_a_bed_dense_up_to_the_drag_zone_reads_the_zones_edge():
    # layers end at the zone's lower edge, 20 mm: a bed 30 mm high (the zone's slowed beads as dense) meets it there
    y, volume = frames(30e-3, 15e-3)
    bed = bed_height(y, volume, slit_y=0.0, y_top=20e-3, diameter=D, depth=DEPTH, **GEOMETRY)
    assert (bed["height_high"], bed["at_top"], bed["frames"]) == (pytest.approx(20e-3), 1, 2)
    assert bed["height_low"] == pytest.approx(15e-3 + 0.1 * D, abs=0.02 * D)
    from granval.reports.curtain import bed_section
    stats = dict(scale=dict(SLAB), bed=bed)
    assert "In 1 of its 2 frames the bed reached the drag zone's lower edge" in bed_section(stats, None)


def test_a_curtain_runs_statistics_carry_its_bed_height(tmp_path):
    from granval.scenes import scene_path
    from granval.scene import load_scene
    from granval.trajectory import read_trajectory
    from synthetic import write_motion
    scene = load_scene(scene_path("curtain.toml"), "ci")      # 2W = 3 mm, slit 1 mm, alpha = 60 deg
    h, d = scene.hopper, 115.5e-6
    depth = scene.box.hi[2] - scene.box.lo[2]
    geometry = dict(half_width=h.half_width, slit=h.slit, angle=h.angle)
    rng = np.random.default_rng(7)
    volume = np.pi / 6 * d ** 3
    # a bed 51 D (5.9 mm) high at fraction 0.55 over the open width, and 400 beads falling below the slit
    ys = []
    for k in range(51):
        c = h.y + (k + 0.5) * d
        ys += [c] * int(round(0.55 * float(open_width(c - h.y, **geometry)) * depth * d / volume))
    ys = np.array(ys)
    width = open_width(ys - h.y, **geometry)
    bed = np.column_stack([(rng.random(len(ys)) - 0.5) * (width - d), ys, rng.random(len(ys)) * depth])
    fall = np.column_stack([(rng.random(400) - 0.5) * h.slit, -rng.random(400) * 2e-3, rng.random(400) * depth])
    time = np.arange(6) * scene.time.output_interval
    start = np.vstack([bed, fall])
    unwrapped = np.repeat(start[None], len(time), axis=0)
    unwrapped[:, len(bed):, 1] -= 0.05 * time[:, None]             # the curtain moves down at 5 cm/s
    run = write_motion(tmp_path / "curtain.h5", time, unwrapped, radius=np.full(len(start), d / 2),
                       box_lo=scene.box.lo, box_hi=scene.box.hi, periodic=scene.box.periodic,
                       attrs=dict(scene=scene.text, preset="ci"))
    stats = curtain_statistics(read_trajectory(run))
    # 0.55 below the edge at 51 D, nothing above: half the bulk lies halfway between the layer centres, at the edge
    assert stats["bed"]["height"] == pytest.approx(51 * d, abs=0.05 * d)
    assert stats["bed"]["frames"] == len(time) and stats["bed"]["bulk_fraction"] == pytest.approx(0.55, rel=0.1)


SLAB = dict(half_width=0.0089, slit=0.0032, angle=60.0)        # scenes/curtain.toml [presets.slab]'s hopper


def curtain_drain(critical=0.035, **hopper):
    """RUN.drain.json of scenes/curtain_drain.toml as `granval drain` writes it."""
    return dict(run="runs/slab/curtain_drain.numba.h5", scene="curtain_drain", critical_height=critical,
                height_measure="surface", critical_top=critical + 3e-4, tallest_bed_height=0.077, lowest_bed_height=0.02, plateau_rate=4.1e-4, **dict(SLAB, **hopper))


def slab_stats(low=0.060, mean=0.075, high=0.088, empty=0):
    return dict(scale=dict(SLAB), bed=dict(height=mean, height_low=low, height_high=high, frames=32,
                                           empty_frames=empty, bulk_fraction=0.6, layer=115.5e-6, half=0.5))


def test_the_report_sets_the_curtains_bed_beside_the_h_c_drained_from_the_same_hopper():
    from granval.reports.curtain import bed_section
    text = bed_section(slab_stats(), curtain_drain())
    assert "bed stood 60.0 to 88.0 mm above the slit (mean 75.0 mm), above the H<sub>c</sub> measured" in text
    assert "35.0 mm, measured by granval drain on this hopper" in text and "drained from 77.0 mm" in text
    # 60 mm is below the paper's 4 (2W) = 71.2 mm for this hopper
    assert "<b>not above</b> the paper's H &ge; 4 (2W) = 71.2 mm" in text
    low = bed_section(slab_stats(low=0.030), curtain_drain())
    assert "<b>not above</b> the H<sub>c</sub> measured for this hopper" in low
    assert "In 3 of its 32 frames the hopper held no bed" in bed_section(slab_stats(empty=3), curtain_drain())
    # one bed height for the bed and the drain, defined once
    assert text.count("Bed height, for the curtain's bed, Fig. 10's channel and granval drain's H<sub>c</sub>") == 1
    assert "half the bed's bulk value (here 60 %" in text


def test_without_a_drain_of_this_hopper_the_h_c_reads_not_measured():
    from granval.reports.curtain import bed_section
    for drain, why in ((None, "not measured (no draining-hopper result for this hopper"),
                       (curtain_drain(half_width=0.003), "the drained one differs: W 3 against 8.9"),
                       (curtain_drain(angle=49.4), "&alpha; 49.4 against 60"),
                       ({k: v for k, v in curtain_drain().items() if k not in ("half_width", "slit")},
                        "records no W, the slit"),
                       ({k: v for k, v in curtain_drain().items() if k != "height_measure"},
                        "written by an older granval drain, on the bead tops")):
        text = bed_section(slab_stats(), drain)
        assert why in text and ">not measured<" in text and "measured for this hopper and" not in text
    unrecorded = bed_section(dict(scale=dict(SLAB)), curtain_drain())
    assert "record no bed height" in unrecorded and "Bed height, for the curtain's bed" in unrecorded


def test_granval_drain_records_the_hopper_it_drained(tmp_path):
    import json
    from granval.cli import main
    from granval.scenes import scene_path
    from synthetic import write_motion
    # a column of beads sinking through the slit plane at a rate that falls below 0.15 m (test_curtain_critical_height)
    r, t = 1.5e-3, np.arange(241) / 30.0
    h = 0.4 - 0.05 * t
    y0 = np.arange(2e-3, 0.4 + 1e-12, 2e-3) - r
    pos = np.zeros((len(t), len(y0), 3))
    pos[..., 1] = y0[None, :] - (0.4 - h)[:, None]
    run = write_motion(tmp_path / "hopper_drain.numba.h5", t, pos, radius=np.full(len(y0), r),
                       attrs=dict(scene=scene_path("hopper_drain.toml").read_text(), preset=""))
    assert main(["drain", str(run)]) == 0
    result = json.loads((tmp_path / "hopper_drain.numba.drain.json").read_text())
    from granval.scene import load_scene
    hopper = load_scene(scene_path("hopper_drain.toml"), None).hopper
    assert (result["half_width"], result["slit"], result["angle"]) == (hopper.half_width, hopper.slit, hopper.angle)
