"""The threaded force kernel (prange, from PARALLEL_FROM particles) writes the tangential springs exactly as the
serial one does: a dense cloud of 1,331 beads with history, against a floor plane, the springs of pairs and walls
after some steps are bitwise those of the serial kernel, and not zero. (Written through a namedtuple inside the
prange loop, the springs once stayed zero in threaded runs only: every history run of 1,000 beads or more then
had no tangential spring at all, while every serial test passed.)"""
import numpy as np
import pytest

import granval.solver.engine as engine
from granval.scene import parse_scene
from test_solver_conservation import cluster


def springs_after(text, steps, serial):
    keep = engine.PARALLEL_FROM
    try:
        engine.PARALLEL_FROM = 10 ** 9 if serial else 1
        model = engine.build_model(parse_scene(text))
        state = engine.initial_state(model)
        engine.advance(model, state, steps)
        return model, state
    finally:
        engine.PARALLEL_FROM = keep


@pytest.mark.parametrize("variant", ["paper", "liggghts"])
def test_threaded_springs_equal_the_serial_ones(variant):
    text = cluster(variant, "history", n=1331, spacing=2.0)
    text += "\n[[walls.plane]]\npoint = [0.0, 0.0005, 0.0]\nnormal = [0.0, 1.0, 0.0]\n"
    m_threaded, threaded = springs_after(text, 40, serial=False)
    m_serial, serial = springs_after(text, 40, serial=True)
    assert m_threaded.kernels.PARALLEL and not m_serial.kernels.PARALLEL
    pair, wall = threaded.nbr[2], threaded.wall_shear
    assert np.count_nonzero(np.abs(pair).sum(axis=1)) > 100 and np.count_nonzero(np.abs(wall).sum(axis=2)) > 10
    np.testing.assert_array_equal(pair, serial.nbr[2])
    np.testing.assert_array_equal(wall, serial.wall_shear)
    np.testing.assert_array_equal(threaded.x, serial.x)
