"""The curtain compared where the paper and the experiment measured, on inputs of known form: a synthetic
2 D x 10 D grid whose lowest row the box cuts short (the `partial` flag, its fewer samples, left out of the heights,
Fig. 9's row and the comparisons), the comparison table's "not reached" where the domain ends above y = -38.1 mm
and its numbers at that height where it reaches it, the edge-to-edge width, and m-dot in a periodic loop whose bed
runs empty (every bead in free fall: the rate is the loop's, the same for any k_n, and the statistics say so)."""
import numpy as np
import pandas as pd
import pytest

from granval.comparison.curtain import (EDGE_FRACTION, full_width_at, heights_of, inventory, row_at, rows_of)
from granval.comparison.flow import mass_flow_rate
from granval.comparison.soft import kn_row
from granval.reports import curtain as report
from granval.trajectory import Trajectory

D = 115.5e-6
ROW = 10 * D          # the grid's row height (Section 4.1)


def synthetic_grid(bottom: float, *, half_width=0.0089, slit_y=0.0) -> pd.DataFrame:
    """A curtain_profile-like grid from the slit down to `bottom`: Gaussian beta(x) with a centreline falling and a
    sigma growing with the drop; samples in proportion to the bin's area, so a row the box cuts holds fewer."""
    y_edges = np.sort(np.unique(np.clip(slit_y - ROW * np.arange(int(np.ceil((slit_y - bottom) / ROW)) + 1),
                                        bottom, slit_y)))
    x_edges = np.linspace(-half_width, half_width, 78)
    cells = []
    for iy in range(len(y_edges) - 1):
        y_lo, y_hi = y_edges[iy], y_edges[iy + 1]
        drop = slit_y - 0.5 * (y_lo + y_hi)
        peak, sigma = 0.55 / (1.0 + 20.0 * drop), 0.6e-3 * (1.0 + 20.0 * drop)
        for ix in range(len(x_edges) - 1):
            x = 0.5 * (x_edges[ix] + x_edges[ix + 1])
            beta = peak * np.exp(-0.5 * (x / sigma) ** 2)
            cells.append(dict(ix=ix, iy=iy, x=x, x_lo=x_edges[ix], x_hi=x_edges[ix + 1], y=0.5 * (y_lo + y_hi),
                              y_lo=y_lo, y_hi=y_hi, beta=beta, beta_err=0.01 * beta + 1e-4,
                              n=int(round(4e5 * beta * (y_hi - y_lo) / ROW)), u_mean=0.0, v_mean=-1.0,
                              u_std=0.01, v_std=0.02))
    grid = pd.DataFrame(cells)
    grid.attrs.update(x_centre=0.0, D=D)
    return grid


def stats_of(bottom: float, *, flow=None) -> dict:
    rows = rows_of(synthetic_grid(bottom))
    heights, source = heights_of(rows, 0.0)
    return dict(rows=rows.to_dict(orient="list"), heights=heights, heights_from=source,
                setting=dict(slit_y=0.0, y_range=[bottom, 0.0]),
                flow=flow or dict(rate=1e-4, err=1e-6, per_depth=0.3, crossings=100, duration=0.3))


def test_the_row_the_box_cuts_is_partial_with_fewer_samples_and_no_height_reads_it():
    rows = rows_of(synthetic_grid(-0.0295))
    assert list(rows["partial"]) == [False] * (len(rows) - 1) + [True]     # 29.5 mm is 25.5 rows of 10 D
    cut = rows.iloc[-1]
    assert cut["y_lo"] == pytest.approx(-0.0295) and cut["samples"] < 0.7 * rows["samples"].iloc[-2]
    assert row_at(rows, cut["y"]) is None                   # only the partial row holds it: not reached
    assert row_at(rows, -0.0381) is None                    # below the whole rows
    whole = row_at(rows, rows["y"].iloc[-2])
    assert whole is not None and whole["iy"] == rows["iy"].iloc[-2]
    heights, source = heights_of(rows, 0.0)
    assert source == "rows" and cut["iy"] not in [h["iy"] for h in heights]   # two of Fig. 6's heights: rows join
    assert [h["paper_y"] for h in heights if h["paper_y"] is not None] == [0.0, -0.0193]
    # a box ending exactly on a row edge has no partial row
    assert not rows_of(synthetic_grid(-30 * ROW))["partial"].any()


def test_the_table_says_not_reached_where_the_domain_ends_above_the_midpoint():
    stats = stats_of(-0.020)
    table = {row[0]: row[3] for row in report.claims(stats)}
    for key in ("centreline &beta; at the midpoint (y = -38.1 mm)",
                "curtain width at the midpoint, edge to edge (full width at 1/10 of the peak &beta;)"):
        assert table[key].startswith("not reached") and "%" not in table[key], key
    shape = pd.DataFrame(stats["rows"]).iloc[16]                 # the whole row holding -19.3 mm answers the shape
    assert shape["y_lo"] <= -0.0193 <= shape["y_hi"]
    assert table["shape of &beta;(x) (FWHM / 2.355&sigma;: 1 Gaussian, 1.47 uniform)"] == \
        f"{shape['shape']:.2f} (row at y = {shape['y'] * 1e3:.2f} mm)"
    assert table["shape of &beta;(x) (FWHM / 2.355&sigma;: 1 Gaussian, 1.47 uniform)"] != "not reached"
    assert report.claims(stats_of(-0.015))[1][3].startswith("not reached")     # -19.3 mm below a 15 mm domain
    # the lowest row is never borrowed for the midpoint: no number of any row appears in the midpoint cells
    low = pd.DataFrame(stats["rows"])
    assert not any(f"{100 * b:.1f} %" in table["centreline &beta; at the midpoint (y = -38.1 mm)"]
                   for b in low["beta_centre"])
    text = report.findings(stats)
    assert "does not reach the curtain's midpoint" in text and "43 %" in text and "points" in text  # only the exit


def test_at_the_midpoint_the_table_sets_the_numbers_of_that_row_beside_the_references():
    stats = stats_of(-0.078)
    mid = row_at(stats["rows"], -0.0381)
    assert mid is not None and mid["y_lo"] <= -0.0381 <= mid["y_hi"] and not mid["partial"]
    table = {row[0]: row[3] for row in report.claims(stats)}
    assert table["centreline &beta; at the midpoint (y = -38.1 mm)"].startswith(f"{100 * mid['beta_centre']:.1f} %")
    width = table["curtain width at the midpoint, edge to edge (full width at 1/10 of the peak &beta;)"]
    assert width.startswith(f"{mid['edge_width'] * 1e3:.2f} mm") and f"FWHM {mid['width'] * 1e3:.2f} mm" in width
    text = report.findings(stats)
    beta = 100 * mid["beta_centre"]
    assert f"{abs(beta - 43):.1f} points {'below' if beta < 43 else 'above'} the paper's 43 %" in text
    assert f"{abs(beta - 21):.1f} points {'below' if beta < 21 else 'above'} the experiment's 21 %" in text
    assert f"{mid['edge_width'] * 1e3 / 4:.2f} of the paper's" in text
    assert [h["paper_y"] for h in stats["heights"]] == [0.0, -0.0193, -0.0381, -0.0572, -0.0762]
    # Fig. 9 reads the same row; a short domain gives its lowest whole row, never the partial one
    row, reached = kn_row(stats)
    assert reached and row["iy"] == mid["iy"]
    short = stats_of(-0.0295)
    row, reached = kn_row(short)
    rows = pd.DataFrame(short["rows"])
    assert not reached and row["iy"] == rows["iy"].iloc[-2] and not row["partial"]


def test_the_edge_width_of_a_gaussian_and_the_row_table_marks_the_partial_row():
    x = np.linspace(-5e-3, 5e-3, 801)
    sigma = 0.7e-3
    beta = 0.4 * np.exp(-0.5 * (x / sigma) ** 2)
    assert full_width_at(x, beta, EDGE_FRACTION) == pytest.approx(2 * np.sqrt(2 * np.log(10)) * sigma, rel=1e-3)
    assert full_width_at(x, beta, 0.5) == pytest.approx(2 * np.sqrt(2 * np.log(2)) * sigma, rel=1e-3)
    html = report.row_table(stats_of(-0.0295))
    assert html.count("(partial)") == 1 and "edge artefacts" in html
    assert "(partial)" not in report.row_table(stats_of(-30 * ROW))


# --- m-dot in a periodic loop ---------------------------------------------------------------------------------

def loop(n: int, *, bed: int, fall_time: float, frames: int = 61, dt=1 / 300, length=0.05, seed=1) -> Trajectory:
    """n beads in a box periodic along y (length m, slit at 0): `bed` of them rest in the hopper for the whole run,
    the rest fall forever at one speed that takes `fall_time` for a loop (a bed run empty: free-fall recycling)."""
    rng = np.random.default_rng(seed)
    t = np.arange(frames) * dt
    start = rng.uniform(-0.02, 0.03, n)
    speed = np.where(np.arange(n) < bed, 0.0, length / fall_time)
    unwrapped = start[None, :] - speed[None, :] * t[:, None]
    lo, hi = -0.02, 0.03
    image = np.floor((unwrapped - lo) / (hi - lo))
    position = np.zeros((frames, n, 3))
    position[..., 1] = unwrapped - image * (hi - lo)
    position[:, :bed, 1] = np.linspace(0.001, 0.01, bed)       # the bed above the slit, at rest
    velocity = np.zeros((frames, n, 3))
    velocity[..., 1] = -speed[None, :]
    images = np.zeros((frames, n, 3), np.int32)
    images[..., 1] = image
    images[:, :bed, 1] = 0
    return Trajectory(step=np.arange(frames), time=t, position=position, image=images, velocity=velocity,
                      angular_velocity=np.zeros_like(velocity), kinetic_energy=np.zeros(frames),
                      radius=np.full(n, 0.5 * D), mass=np.full(n, 2.1e-9), fixed=np.zeros(n, bool),
                      box_lo=np.array([-0.003, lo, 0.0]), box_hi=np.array([0.003, hi, 3 * D]),
                      periodic=(False, True, True))


def test_a_bed_run_empty_gives_the_loops_rate_and_the_statistics_say_so():
    # every bead falling, one loop per 0.15 s: one passage per bead in a 0.15 s window, whatever else changes
    runs = [loop(3000, bed=0, fall_time=0.15, seed=s) for s in (1, 2)]
    flows = [mass_flow_rate(r, 0.0, t_start=0.05) for r in runs]
    for r, f in zip(runs, flows):
        assert f.rate == pytest.approx(3000 * 2.1e-9 / 0.15, rel=0.01)       # N m / T_loop: no k_n in it
        inv = inventory(r, 0.0, 0.05, f.crossings, slow=0.05)
        assert inv["passages_per_bead"] == pytest.approx(1.0, abs=0.01) and inv["bed_share_min"] == 0.0
    # a hopper that keeps a bed: its beads at rest above the slit are the bed's share
    kept = loop(3000, bed=2000, fall_time=0.15)
    f = mass_flow_rate(kept, 0.0, t_start=0.05)
    inv = inventory(kept, 0.0, 0.05, f.crossings, slow=0.05)
    assert inv["bed_share_min"] == pytest.approx(2000 / 3000) and inv["passages_per_bead"] == pytest.approx(1 / 3,
                                                                                                            abs=0.01)


def kn_stats(k_n: float, rate: float, bed_min: float, bottom=-0.0295) -> dict:
    s = stats_of(bottom, flow=dict(rate=rate, err=0.1 * rate, per_depth=1.0, crossings=8601, duration=0.15,
                                   passages_per_bead=0.99, bed_share=bed_min + 0.01, bed_share_min=bed_min))
    s.update(scale=dict(normal_stiffness=k_n, depth_diameters=3.0), info=dict(run_seconds=1.0))
    return s


def test_the_k_n_table_shows_each_runs_own_rate_and_names_a_starved_loop():
    starved = [kn_stats(k, 1.2081e-4, 0.0) for k in (3.2, 10, 32)]
    html = report.kn_section(starved)
    assert "vanishes during the window" in html and "no measure of how the discharge depends" in html
    assert "0.990" in html and "does not reach y = -38.1 mm" in html
    moving = [kn_stats(k, r, 0.6, bottom=-0.078) for k, r in ((3.2, 1.3e-4), (10, 1.2e-4), (32, 1.1e-4))]
    html = report.kn_section(moving)
    for rate in ("0.00013 &plusmn;", "0.00012 &plusmn;", "0.00011 &plusmn;"):
        assert rate in html                           # each row its own run's m-dot, not one number for all
    assert "vanishes" not in html and "is the hopper's discharge" in html and "at y = -38.1 mm, the paper's" in html


# --- the slab preset at the paper's heights, its k_n study and its drain ---------------------------------------

def test_the_slab_preset_is_the_papers_hopper_in_a_3_d_slab_down_past_the_curtains_end():
    from granval.comparison.curtain import MIN_PAIRS
    from granval.comparison.velocities import PAPER_FRAME_RATE
    from granval.scene import load_scene
    from granval.scenes import scene_path
    s = load_scene(scene_path("curtain.toml"), preset="slab")
    h = s.hopper
    assert (2 * h.half_width, h.slit, h.angle) == pytest.approx((0.0178, 0.0032, 60.0))
    assert s.contact.normal_stiffness == 32.0 and s.time.steps_per_collision == 15.0
    depth = s.box.hi[2] - s.box.lo[2]
    assert depth == pytest.approx(3 * D) and tuple(h.z_range) == pytest.approx((0.0, 3 * D))
    assert s.box.periodic == (False, True, True)
    assert s.box.lo[1] <= -0.0762 - ROW / 2          # the row holding -76.2 mm is whole: the box goes below it
    assert len(s.particles.radius) == 360000
    # the drag zone sits above the bed (the settled top: the beads' volume at ~0.55 packing over the hopper)
    volume = (4 / 3 * np.pi * s.particles.radius ** 3).sum() / 0.55 / depth
    plates = 0.5 * (2 * h.half_width + h.slit) * (h.half_width - h.slit / 2) * np.tan(np.radians(h.angle))
    top = (h.half_width - h.slit / 2) * np.tan(np.radians(h.angle)) + (volume - plates) / (2 * h.half_width)
    assert 0.0762 < top < s.drag.lo[1] < top + 0.01 and s.drag.hi[1] < s.box.hi[1]
    # steady down to -76.2 mm by the statistics' start (free fall from the slit takes about 0.12 s), then at least
    # MIN_PAIRS of the paper's 30 fps frame pairs
    assert s.statistics.start >= np.sqrt(2 * 0.0762 / 9.81) + 0.05
    assert (s.time.duration - s.statistics.start) * PAPER_FRAME_RATE >= MIN_PAIRS
    assert (PAPER_FRAME_RATE * s.time.output_interval) == pytest.approx(1 / 3)   # 30 fps pairs: every third frame


def test_the_slab_k_n_study_runs_on_the_curtains_own_bed_and_ci_is_unchanged():
    from granval import matrix
    m = matrix.load()
    x = m.expand("slab")
    curtain = "slab/curtain.r1.numba-static"
    assert x.curtain_stats == [curtain + ".curtain.json"]
    assert x.kn_stats == [curtain + ".curtain.json", curtain + "-kn10.curtain.json", curtain + "-kn3.2.curtain.json"]
    kn_runs = {p: r for p, r in x.runs.items() if p.startswith("slab/curtain")}
    assert set(kn_runs) == {curtain, curtain + "-kn10", curtain + "-kn3.2"}
    assert {r.bed.name for r in kn_runs.values()} == {"curtain.r1.settled.h5"}          # one bed, settled once
    assert not any("--depth-diameters" in r.command() for r in kn_runs.values())       # the scene is 3 D already
    assert [r.command()[r.command().index("--stiffness") + 1] for r in kn_runs.values() if "--stiffness" in
            r.command()] == ["10", "3.2"]
    rules = matrix.make_rules(x)
    assert f"$(RUNS)/slab/figures/scene-curtain.png: $(RUNS)/{curtain}.h5" in rules
    assert "\t$(GRANVAL) snapshot $< --strip 6 --out $@" in rules
    # ci keeps its own study at --depth-diameters 3 (the pinned commands: tests/pipeline/test_pipeline_matrix.py)
    ci = m.expand("ci")
    assert all(p.startswith("ci/curtain-d3.") for p in ci.kn_stats)
    assert [p for p, _, _ in ci.curtain_pictures] == ["ci/figures/scene-curtain.png", "ci/figures/frames-curtain.png"]


def test_a_bad_at_scene_depth_is_one_error_naming_it(tmp_path):
    from granval import matrix
    from granval.schema import SceneError
    bad = tmp_path / "matrix.toml"
    bad.write_text(matrix.MATRIX_FILE.read_text().replace('at_scene_depth = ["slab"]', 'at_scene_depth = "slab"'))
    with pytest.raises(SceneError, match="at_scene_depth"):
        matrix.load(bad)


def test_the_drain_scene_is_the_slab_hopper_without_recycling():
    from granval.scene import load_scene
    from granval.scenes import scene_path
    drain = load_scene(scene_path("curtain_drain.toml"), preset="slab")
    slab = load_scene(scene_path("curtain.toml"), preset="slab")
    for a, b in ((drain.hopper.half_width, slab.hopper.half_width), (drain.hopper.slit, slab.hopper.slit),
                 (drain.hopper.angle, slab.hopper.angle), (drain.contact.normal_stiffness, 32.0),
                 (drain.box.hi[2] - drain.box.lo[2], slab.box.hi[2] - slab.box.lo[2])):
        assert a == pytest.approx(b)
    assert drain.box.periodic == (False, False, True) and drain.drag is None
    # the drained beads leave the run through the sink, six slit widths below the slit: no bin floor, no heap
    assert not [p for p in drain.planes if p.normal[1] > 0.5]
    assert drain.sink is not None and drain.sink.below_y <= drain.hopper.y - 6 * drain.hopper.slit


def test_the_ci_drains_bed_stays_above_the_plates_for_the_six_windows_granval_drain_needs():
    """`make curtain-drain PRESET=ci` (`granval drain --window W --t-start T`, the Makefile's) keeps the windows
    whose centre is past T and whose bed surface stands above the plates' top, and needs 6: the ci run lasts until the
    sixth ends, and its bed, packed at most at random close packing, still stands 2 D above the plates by then
    though draining at twice the top of the periodic Beverloo band (the ci run drains at 1.86 times it)."""
    import math
    import re
    from pathlib import Path
    from granval.comparison.drain import beverloo_band, drain_geometry
    from granval.scene import load_scene
    from granval.scenes import scene_path
    make = (Path(__file__).parents[2] / "Makefile").read_text()
    window, t_start = map(float, re.search(r"drain \$< --window (\S+) --t-start (\S+)", make).groups())
    scene = load_scene(scene_path("curtain_drain.toml"), preset="ci")
    first = math.ceil(t_start / window - 0.5 - 1e-9)        # the first window whose centre is past t_start
    needed = (first + 6) * window                          # the end of the sixth
    assert scene.time.duration >= needed - 1e-9
    h, free = scene.hopper, ~scene.particles.fixed
    diameter = float(2.0 * scene.particles.radius[free].mean())
    solid = float((4.0 / 3.0 * np.pi * scene.particles.radius[free] ** 3).sum())
    floor, section = drain_geometry(scene)
    depth = float(h.z_range[1] - h.z_range[0])
    hopper_volume = 0.5 * (h.slit + 2.0 * h.half_width) * (floor - h.y) * depth     # the V below the plates' top
    top_rate = beverloo_band(density=scene.material.density, gravity=9.81, slit_width=h.slit, slit_length=depth,
                             diameter=diameter, periodic=True)[1]
    drained = 2.0 * top_rate * needed / scene.material.density                     # solid volume, m^3
    packing = 0.64                                   # the densest bed stands lowest
    height = ((solid - drained) / packing - hopper_volume) / section              # above the plates at `needed`
    assert height >= 2.0 * diameter, f"{height * 1e3:.2f} mm above the plates at t = {needed:g} s"
