"""Like-for-like: one scene in the Numba engine and in a reference engine (LIGGGHTS or LAMMPS), frame by frame.

The engines' test folders share these: `run_both` runs a scene's text in both and checks they wrote the same
steps; `relative_difference` is a quantity's worst difference over every frame and particle, relative to its
largest value in the reference; `assert_like_for_like` holds positions, velocities and spins (and, where asked,
the kinetic energies) to a tolerance.
"""
import numpy as np

from granval.lammps_inputs.runner import run_lammps
from granval.liggghts_inputs.runner import run_liggghts
from granval.scene import parse_scene
from granval.solver.engine import run_scene
from granval.trajectory import read_trajectory

RUNNERS = {"liggghts": run_liggghts, "lammps": run_lammps}
FIELDS = ("position", "velocity", "angular_velocity")


def run_both(engine, text, folder):
    """The scene `text` run in the Numba engine (folder/numba.h5) and in `engine` (folder/ENGINE.h5): both
    trajectories, read back, after checking that they hold the same steps."""
    scene = parse_scene(text)
    run_scene(scene, folder / "numba.h5", progress=False)
    RUNNERS[engine](scene, folder / f"{engine}.h5", progress=False)
    numba, peer = read_trajectory(folder / "numba.h5"), read_trajectory(folder / f"{engine}.h5")
    assert np.array_equal(numba.step, peer.step)
    return numba, peer


def relative_difference(a, b, name):
    """max |x - y| over all frames and particles, relative to the scale max |y| of the quantity."""
    x, y = getattr(a, name), getattr(b, name)
    scale = np.abs(y).max()
    return float(np.abs(x - y).max() / scale) if scale > 0 else float(np.abs(x).max())


def assert_like_for_like(a, b, tol=1e-8, energy_rtol=None):
    """Every field of `a` within `tol` of `b` (relative_difference); with `energy_rtol`, the kinetic energies of
    every frame too, relative to `b`'s."""
    for name in FIELDS:
        diff = relative_difference(a, b, name)
        assert diff <= tol, f"{name}: max relative difference {diff:.3e} > {tol:g}"
    if energy_rtol is not None:
        np.testing.assert_allclose(a.kinetic_energy, b.kinetic_energy, rtol=energy_rtol)
