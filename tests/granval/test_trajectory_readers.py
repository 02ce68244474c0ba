"""Other programs read a run of either engine and get the file's own numbers: MDAnalysis's H5MDReader (units
converted) and meshio's XDMF time-series reader (the RUN.xdmf written next to every run)."""
import h5py
import numpy as np
import pytest

from conftest import require_liggghts
from scene_text import scene_toml
from granval.liggghts_inputs.runner import run_liggghts
from granval.scene import parse_scene
from granval.solver.engine import run_scene
from granval.trajectory import UNITS, read_trajectory, xdmf_path

# three beads in a periodic box over a floor, one of them fixed: every array a reader sees varies per particle
SCENE = scene_toml(
    particles=[dict(position=(0.0, 0.0, 0.00205), velocity=(0.3, 0.0, -0.5), angular_velocity=(0.0, 20.0, 0.0),
                    radius=0.002),
               dict(position=(0.005, 0.0, 0.0021), radius=0.002, fixed=True),
               dict(position=(-0.006, 0.004, 0.008), velocity=(-0.2, 0.4, 0.1), radius=0.0015)],
    planes=[((0.0, 0.0, 0.0), (0.0, 0.0, 1.0))], box=((-0.01, -0.01, 0.0), (0.01, 0.01, 0.02), (True, True, False)),
    density=2500.0, restitution=0.9, friction=0.3, normal_stiffness=1.0e4, variant="liggghts",
    duration=4.0e-4, output_interval=5.0e-5, gravity=(0.0, 0.0, -9.81))


@pytest.fixture(scope="module", params=["numba", "liggghts"])
def run(request, tmp_path_factory):
    """One run of the scene per engine (LIGGGHTS' missing binary fails in CI, as the `liggghts` fixture says)."""
    scene = parse_scene(SCENE)
    out = tmp_path_factory.mktemp(request.param) / "run.h5"
    if request.param == "liggghts":
        require_liggghts()
        run_liggghts(scene, out, progress=False)
    else:
        run_scene(scene, out, progress=False)
    return out


def test_every_element_carries_its_h5md_unit(run):
    with h5py.File(run, "r") as f:
        g = f["particles/all"]
        for name in ("position", "velocity", "angular_velocity"):
            assert g[f"{name}/value"].attrs["unit"] == UNITS[name]
            assert g[f"{name}/time"].attrs["unit"] == "s"
        assert "unit" not in g["image/value"].attrs           # image counts are pure numbers
        assert g["box/edges/value"].attrs["unit"] == "m" and g["box/offset"].attrs["unit"] == "m"
        assert g["radius"].attrs["unit"] == "m" and g["mass"].attrs["unit"] == "kg"
        assert f["observables/kinetic_energy/value"].attrs["unit"] == "J"
        assert g["box/edges/value"].shape == (len(g["position/time"]), 3)


def test_mdanalysis_reads_positions_and_velocities_with_units_converted(run):
    pytest.importorskip("MDAnalysis")   # a test dependency ([test] extra): installed by make test
    from MDAnalysis.coordinates.H5MD import H5MDReader

    from granval.readers import METRES_PER_ANGSTROM, teach_mdanalysis_si
    teach_mdanalysis_si()
    traj = read_trajectory(run)
    reader = H5MDReader(str(run), convert_units=True)
    assert reader.units == {"time": "s", "length": "m", "velocity": "m/s", "force": None}
    assert reader.n_frames == len(traj.time) > 2 and reader.n_atoms == 3
    for k, ts in enumerate(reader):
        # MDAnalysis works in Angstrom, ps and Angstrom/ps, single precision
        np.testing.assert_allclose(ts.positions * METRES_PER_ANGSTROM, traj.position[k], rtol=1e-6, atol=1e-12)
        np.testing.assert_allclose(ts.velocities * 100.0, traj.velocity[k], rtol=1e-6, atol=1e-9)
        assert ts.time == pytest.approx(traj.time[k] * 1e12)
        np.testing.assert_allclose(ts.dimensions[:3] * METRES_PER_ANGSTROM, traj.box_hi - traj.box_lo, rtol=1e-6)
        assert ts.data["kinetic_energy"] == traj.kinetic_energy[k]
    moved = traj.position[-1] - traj.position[0]
    assert np.abs(moved[[0, 2]]).max() > 1e-5 and np.abs(moved[1]).max() == 0.0   # free beads move, fixed does not
    reader.close()


def test_old_files_without_units_still_read(run, tmp_path):
    """A run written before the units (edges a fixed dataset, the corner called origin) reads the same."""
    old = tmp_path / "old.h5"
    with h5py.File(run, "r") as src, h5py.File(old, "w") as dst:
        for key in src:
            src.copy(key, dst)
        dst.attrs.update(src.attrs)
        box = dst["particles/all/box"]
        edges = box["edges/value"][0]
        del box["edges"]
        box["edges"] = edges
        box["origin"] = box["offset"][()]
        del box["offset"]
    a, b = read_trajectory(run), read_trajectory(old)
    np.testing.assert_array_equal(a.box_lo, b.box_lo)
    np.testing.assert_array_equal(a.box_hi, b.box_hi)
    np.testing.assert_array_equal(a.position, b.position)


def test_meshio_reads_the_xdmf_beside_the_run_frame_by_frame(run):
    meshio = pytest.importorskip("meshio")   # a test dependency ([test] extra): installed by make test
    traj = read_trajectory(run)
    xdmf = xdmf_path(run)
    assert xdmf == run.with_name("run.xdmf") and xdmf.exists()
    assert not list(run.parent.glob("*.partial"))
    with meshio.xdmf.TimeSeriesReader(xdmf) as reader:
        assert reader.num_steps == len(traj.time)
        points, cells = reader.read_points_cells()
        assert cells[0].type == "vertex" and len(cells[0].data) == 3
        np.testing.assert_array_equal(points, traj.position[0])
        for k in range(reader.num_steps):
            t, point_data, _ = reader.read_data(k)
            assert t == traj.time[k]
            np.testing.assert_array_equal(point_data["velocity"], traj.velocity[k])
            np.testing.assert_array_equal(point_data["radius"], traj.radius)
            np.testing.assert_array_equal(point_data["fixed"].astype(bool), traj.fixed)
            # meshio keeps the first frame's geometry as the mesh; each frame's own grid holds its positions
            reader.mesh_grid = reader.collection[k]
            np.testing.assert_array_equal(reader.read_points_cells()[0], traj.position[k])
    assert not np.array_equal(traj.position[0], traj.position[-1])
