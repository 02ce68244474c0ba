"""The [sink] (solver/sink.py): a free bead that falls below y = below_y leaves the run at the next neighbour-list
rebuild, parked at rest at the box's bottom, out of every free bead's reach; the rest of the run goes on as if it
had gone. Its run resumes bit for bit, `granval drain` counts its removed beads as drained, and the other engines
refuse it."""
import math

import numpy as np
import pytest

from granval.comparison.drain import drain_analysis, drain_geometry
from granval.comparison.flow import mass_flow_history
from granval.scene import SceneError, parse_scene, sink_floor
from granval.solver import checkpoint as ckpt
from granval.solver import sink
from granval.solver.engine import advance, build_model, copy_state, initial_state, rebuild, run_scene
from granval.solver.guards import EnergyGuard
from granval.trajectory import read_trajectory
from scene_text import scene_toml

G = 9.81
R = 0.0015
BOX = ((-0.01, -0.01, -0.01), (0.03, 0.05, 0.01), (False, False, False))


def falling_pair(below_y=0.0, box=BOX) -> str:
    """Bead A starts 2 mm above the sink, bead B 2.5 R aside and 18 mm higher, out of its reach: A falls through
    the sink at t = 20 ms, B stays above it for the 50 ms."""
    text = scene_toml(particles=[dict(position=(0.0, below_y + 0.002, 0.0)),
                                 dict(position=(2.5 * R, below_y + 0.02, 0.0))],
                      box=box, gravity=(0.0, -G, 0.0), duration=0.05, output_interval=0.001,
                      normal_stiffness=1.0e4, friction=0.0)
    return text + f"[sink]\nbelow_y = {below_y!r}\n"


def test_a_bead_through_the_sink_is_parked_at_rest_and_its_neighbour_falls_freely(tmp_path):
    scene = parse_scene(falling_pair())
    model = build_model(scene)
    assert model.effects.sink and not model.effects.fixed_particles   # the kernels' FIXED switch is off
    out = tmp_path / "pair.h5"
    meta = run_scene(scene, out, progress=False)
    traj = read_trajectory(out)
    t = traj.time
    assert not traj.fixed.any()                       # the removed bead is a free bead of the trajectory
    assert meta["sink_removed"] == 1 and traj.attrs["sink_removed"] == 1
    y0 = scene.particles.position[:, 1]
    # B: free fall, the closed form (Verlet is exact for a constant force, to round-off)
    np.testing.assert_allclose(traj.position[:, 1, 1], y0[1] - 0.5 * G * t ** 2, rtol=0, atol=1e-12)
    np.testing.assert_allclose(traj.velocity[:, 1, 1], -G * t, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(traj.position[:, 1, [0, 2]], np.tile(scene.particles.position[1, [0, 2]],
                                                                       (len(t), 1)))
    # A: free fall until it is below the sink, then parked at y = box lo + R, at rest, for ever
    parked = np.array([0.0, BOX[0][1] + R, 0.0])
    gone = np.flatnonzero((traj.position[:, 0] == parked).all(axis=1))
    assert len(gone) and gone[-1] == len(t) - 1 and np.all(np.diff(gone) == 1)
    first = gone[0]
    half_skin = 0.5 * model.skin
    assert t[first] > math.sqrt(2 * 0.002 / G)                 # below the sink only after it crossed it,
    assert traj.position[first - 1, 0, 1] > -half_skin          # and removed at a rebuild before half a skin more
    np.testing.assert_allclose(traj.position[:first, 0, 1], y0[0] - 0.5 * G * t[:first] ** 2, rtol=0, atol=1e-12)
    assert np.all(traj.velocity[first:, 0] == 0.0)
    # no list row of it, none naming it; the energy guard's work of gravity counts it down to its parking place
    state = initial_state(model)
    guard = EnergyGuard.for_scene(scene, 0.0)
    advance(model, state, model.timestep.total_steps)
    start, index, _ = state.nbr
    assert state.removed.tolist() == [True, False] and model.fixed.tolist() == [True, False]
    assert start[1] - start[0] == 0 and 0 not in index.tolist()
    mass = model.mass
    expected = mass[0] * G * (y0[0] - parked[1]) + mass[1] * G * (y0[1] - state.x[1, 1])
    assert guard.gravity_work(model, state) == pytest.approx(expected, rel=1e-12)
    assert guard.problem(model, state, 0.5 * mass[1] * state.v[1, 1] ** 2) is None


# A hopper drained through a sink: D = 2 mm beads in a channel 2W = 10 mm wide, periodic depth 4 D, slit 6 mm
# (3 D), the beads dropped from a lattice above the plates (no settling: the bed forms as it falls), the sink 10 mm
# below the slit, the box's bottom 5 mm below that (the parking room is skin + 3 R_max = 3.7 mm)
HOPPER = """
[material]
density = 2600.0
restitution = 0.5
friction = 0.3
[contact]
normal_stiffness = 1.0e4
tangential = "history"
[time]
steps_per_collision = 15
duration = 0.3
output_interval = 0.005
[gravity]
acceleration = [0.0, -9.81, 0.0]
[box]
lo = [-0.005, -0.015, 0.0]
hi = [0.005, 0.08, 0.008]
periodic = [false, false, true]
[[walls.plane]]
point = [-0.005, 0.0, 0.0]
normal = [1.0, 0.0, 0.0]
[[walls.plane]]
point = [0.005, 0.0, 0.0]
normal = [-1.0, 0.0, 0.0]
[hopper]
half_width = 0.005
slit = 0.006
angle = 60.0
y = 0.0
z_range = [0.0, 0.008]
[sample]
count = 200
mean_diameter = 0.002
std_fraction = 0.02
region_lo = [-0.005, 0.004, 0.0]
region_hi = [0.005, 0.08, 0.008]
seed = 7
[settle]
duration = 0.5
rest_speed = 0.02
floor_y = 0.0
[sink]
below_y = -0.01
"""


def hopper_scene(text=HOPPER):
    """The hopper opened as it stands: no settling (the [settle] table is there for the bed's key)."""
    import dataclasses
    return dataclasses.replace(parse_scene(text, "hopper.toml"), settle=None)


@pytest.fixture(scope="module")
def drained(tmp_path_factory):
    """The hopper's bed settled (the protocol, slit closed: no sink) and drained through the sink: (the opened
    scene, the run's path, its metadata)."""
    from granval.protocol import prepare
    folder = tmp_path_factory.mktemp("sink")
    opened, info = prepare(parse_scene(HOPPER, str(folder / "hopper.toml")), folder / "states", log=lambda *_: None)
    assert info["settled_at_rest"] and opened.sink is not None
    out = folder / "drained.h5"
    return opened, out, run_scene(opened, out, progress=False)


def test_a_column_draining_through_a_sink_loses_exactly_the_beads_below_it(drained):
    """Frame by frame: no free bead lies more than half the skin below below_y, every removed bead is parked at
    rest, and a rebuild removes exactly the free beads below below_y; by the end every bead has gone."""
    scene = drained[0]
    model = build_model(scene)
    state = initial_state(model)
    below_y, half_skin = scene.sink.below_y, 0.5 * model.skin
    parked_y = scene.box.lo[1] + model.radius
    assert not state.removed.any()
    seen_below = 0
    for _ in range(model.timestep.frames):
        advance(model, state, model.timestep.steps_per_frame)
        free, gone = ~state.removed, state.removed
        assert np.all(state.x[free, 1] >= below_y - half_skin)
        assert np.all(state.x[gone, 1] == parked_y[gone]) and np.all(state.v[gone] == 0.0)
        assert np.array_equal(model.fixed, gone)        # the Model's fixed beads are the State's removed ones
        below = free & (state.x[:, 1] < below_y)
        seen_below += int(below.any())
        again = copy_state(state)
        rebuild(model, again)
        assert np.array_equal(again.removed, state.removed | below)
        assert np.all(again.x[~again.removed, 1] >= below_y)
        sink.match(model, state)                        # (the rebuild was the copy's)
    assert seen_below > 0                               # some frames ended with a bead not yet removed
    assert state.removed.all() and scene.particles.count == 200


def test_granval_drain_counts_the_removed_beads_as_drained(drained):
    scene, out, meta = drained
    traj = read_trajectory(out)
    assert meta["sink_removed"] == scene.particles.count and not traj.fixed.any()
    assert 0 < meta["sink_free_particle_steps"] < meta["steps"] * scene.particles.count
    floor, section = drain_geometry(scene)
    window = 0.02
    history = mass_flow_history(traj, scene.hopper.y, window=window, cross_section=section, floor=floor)
    # every bead passed the slit once and stayed below it: the whole bed drained
    assert (history["mass_flow_rate"] * window).sum() == pytest.approx(traj.mass.sum(), rel=1e-9)
    result = drain_analysis(traj, scene.hopper.y, cross_section=section, floor=floor, window=window,
                            t_start=window)
    # each window's rate is what left the space above the slit in it (all beads counted, removed or not)
    above = traj.mass @ (traj.position[..., 1] >= scene.hopper.y).T
    for _, row in result.history.iterrows():
        start = int(np.argmin(np.abs(traj.time - (row["time"] - window / 2))))
        stop = int(np.argmin(np.abs(traj.time - (row["time"] + window / 2))))
        assert row["mass_flow_rate"] == pytest.approx((above[start] - above[stop]) / window, rel=1e-9)
    assert result.plateau_rate > 0.0


class Killed(Exception):
    """Stands for SIGKILL right after a checkpoint was written."""


def test_a_run_killed_after_beads_were_removed_resumes_bit_for_bit(drained, tmp_path, monkeypatch):
    scene, reference, meta = drained
    out = tmp_path / "resumed.h5"
    save = ckpt.save_checkpoint

    def save_then_die(path, facts, state):
        save(path, facts, state)
        if facts["frames"] >= 31:
            raise Killed
    monkeypatch.setattr(ckpt, "save_checkpoint", save_then_die)
    with pytest.raises(Killed):
        run_scene(scene, out, progress=False, checkpoint_frames=5)
    _, arrays = ckpt.load_checkpoint(ckpt.checkpoint_path(out))
    assert 0 < arrays["removed"].sum() < scene.particles.count   # some beads gone, some still there
    monkeypatch.setattr(ckpt, "save_checkpoint", save)
    said = []
    again = run_scene(scene, out, progress=False, checkpoint_frames=5, resume=True, say=said.append)
    assert any("resuming" in line for line in said) and again["resumed_from_step"] > 0
    a, b = read_trajectory(out), read_trajectory(reference)
    for name in ("step", "time", "position", "image", "velocity", "angular_velocity", "kinetic_energy"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    for name in ("sink_removed", "sink_free_particle_steps"):
        assert again[name] == meta[name] and a.attrs[name] == b.attrs[name]


def test_the_settled_beds_key_does_not_depend_on_the_sink():
    from granval.protocol.key import state_key
    key = state_key(parse_scene(HOPPER))
    assert state_key(parse_scene(HOPPER.replace("below_y = -0.01", "below_y = -0.005"))) == key
    assert state_key(parse_scene(HOPPER.replace("[sink]\nbelow_y = -0.01\n", ""))) == key
    assert state_key(parse_scene(HOPPER.replace("friction = 0.3", "friction = 0.2"))) != key


def test_a_bed_may_be_cut_from_a_parent_with_a_sink():
    from granval.protocol.cut import check_cut
    parent = parse_scene(HOPPER, "parent.toml")
    child = parse_scene(HOPPER.replace("[sink]\nbelow_y = -0.01\n", ""), "child.toml")
    p = parent.particles
    keep = p.position[:, 1] < 0.02
    check_cut(child, parent, p.position[keep], p.radius[keep])       # not refused: the sink plays no part
    other = parse_scene(HOPPER.replace("friction = 0.3", "friction = 0.2"), "other.toml")
    with pytest.raises(SceneError, match="another material"):
        check_cut(child, other, p.position[keep], p.radius[keep])


def refused(text: str) -> str:
    with pytest.raises(SceneError) as caught:
        parse_scene(text, "s.toml")
    message = str(caught.value)
    assert "\n" not in message and message.startswith("s.toml: [sink]: below_y = "), message
    return message


def test_the_sink_needs_a_box_to_park_in_not_periodic_along_y():
    no_box = scene_toml(particles=[dict(position=(0.0, 0.002, 0.0))], gravity=(0.0, -G, 0.0))
    assert "a scene with a [box]" in refused(no_box + "[sink]\nbelow_y = 0.0\n")
    periodic = falling_pair(box=(BOX[0], BOX[1], (False, True, False)))
    assert "periodic along y" in refused(periodic)


def test_the_sink_leaves_room_to_park_below_it_and_lies_inside_the_box():
    scene = parse_scene(falling_pair())
    lowest = sink_floor(scene)
    skin = scene.skin * 2.0 * R
    assert lowest == pytest.approx(BOX[0][1] + skin + 3 * R, rel=1e-12)
    low = refused(falling_pair(below_y=lowest - 1e-5))
    assert f"({lowest:.6g}, {BOX[1][1]:.6g}) m" in low and f"skin + 3 R_max = {skin + 3 * R:.4g} m" in low
    parse_scene(falling_pair(below_y=lowest + 1e-5))
    assert "below [box] hi y" in refused(falling_pair(below_y=BOX[1][1]))


def test_the_sink_lies_below_the_hoppers_slit():
    assert "below [hopper] y, the slit" in refused(HOPPER.replace("below_y = -0.01", "below_y = 0.0"))
    parse_scene(HOPPER.replace("below_y = -0.01", "below_y = -0.001"))


@pytest.mark.parametrize("engine", ["liggghts", "lammps"])
def test_the_other_engines_refuse_a_sink_in_one_line(tmp_path, engine):
    from granval.lammps_inputs.render import LammpsError, render_scene as render_lammps
    from granval.liggghts_inputs.render import LiggghtsError, render_scene as render_liggghts
    render, error = {"liggghts": (render_liggghts, LiggghtsError), "lammps": (render_lammps, LammpsError)}[engine]
    folder = tmp_path / "deck"
    with pytest.raises(error, match=r"\[sink\] below_y = 0.0 .*the Numba engine's alone") as caught:
        render(parse_scene(falling_pair()), folder)
    assert "\n" not in str(caught.value) and not folder.exists()


@pytest.mark.parametrize("command", ["run", "plan"])
@pytest.mark.parametrize("engine", ["liggghts", "lammps"])
def test_granval_refuses_a_sink_for_another_engine_before_anything_runs(tmp_path, capsys, command, engine):
    from granval import cli
    path = tmp_path / "pair.toml"
    path.write_text(falling_pair())
    extra = ["--out", str(tmp_path / "run.h5")] if command == "run" else []
    code = cli.main([command, str(path), "--engine", engine, *extra])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and f"engine {engine} has no sink" in err, err
    assert not (tmp_path / "run.h5").exists()


def test_plan_names_the_sink_and_prices_the_run_as_at_most(tmp_path, capsys):
    from granval import cli
    from granval.studies.cost import stages
    scene = parse_scene(falling_pair())
    assert stages(scene)[-1].sink and not stages(parse_scene(falling_pair().split("[sink]")[0]))[-1].sink
    path = tmp_path / "pair.toml"
    path.write_text(falling_pair())
    assert cli.main(["plan", str(path)]) == 0
    out = capsys.readouterr().out
    assert "sink (free beads below [sink] below_y leave the run): on" in out
    assert "sink: a free bead whose centre falls below y = 0 m leaves the run" in out
    run = next(line for line in out.splitlines() if line.strip().startswith("run (numba"))
    assert "at most 2 particles" in run and "the beads the [sink] removes cost nothing" in run
