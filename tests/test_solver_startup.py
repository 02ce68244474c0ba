"""A new kernel set compiles on two cores (solver/startup.py): the helper's work is really loaded, not compiled
again, and the steps are bitwise those of kernels compiled in one process.

The probe is a fresh process with empty kernel and Numba caches, so nothing is loaded from an earlier test."""
import hashlib
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
from numba import njit

from compile_count import COUNTING
from energy_scenes import discharging_channel
from granval.scene import parse_scene
from granval.solver import startup
from granval.solver.engine import advance, build_model, initial_state

HERE = Path(__file__).parent

PROBE = COUNTING + """
sys.path.insert(0, sys.argv[1])
from energy_scenes import discharging_channel
from granval.scene import parse_scene
from granval.solver.engine import advance, build_model, initial_state
from test_solver_startup import digest
out = {}
for integrator in sys.argv[2:]:
    compiled.clear()
    model = build_model(parse_scene(discharging_channel(integrator=integrator)))
    state = initial_state(model)
    advance(model, state, 30)
    out[integrator] = dict(compiled=dict(compiled), digest=digest(state))
print(json.dumps(out))
"""

# what the helper compiles (startup.step_jobs, startup.shares) and this process then loads from the cache. The
# probe's first kernel set (Verlet) is the machine's first: the list builder is not on disk yet, so the helper
# compiles it, the rebuild and the fused kick and drift, and this process the other passes (OWN) after the force
# kernel, whose first evaluation also builds the blocks' tested entries and the springs' twins. The second (RK2)
# finds the builder compiled: the helper takes every job.
HELPER = {"verlet": {"build_neighbours", "_scan", "kick_drift", "rebuild"},
          "rk2": {"build_neighbours", "_scan", "rebuild", "max_displacement_squared"}}
OWN = {"verlet": {"half_kick", "held_springs", "energy_sums", "contacts_for", "twin_entries"},
       "rk2": {"contacts_for"}}  # twin_entries (not specialised) is compiled once per machine


@pytest.fixture
def helper():
    """A helper must be possible in CI (Linux, two cores: fail, never skip); elsewhere its absence skips."""
    if not startup.helper_possible():
        if os.environ.get("CI"):
            pytest.fail("CI is set but no compile helper is possible here (needs Linux and two cores, "
                        f"{startup.SWITCH} not 0)")
        pytest.skip("no compile helper here (needs Linux and two cores)")


def digest(state) -> str:
    """SHA-256 of a state's positions, velocities, spins and neighbour list."""
    return hashlib.sha256(b"".join(a.tobytes() for a in (state.x, state.v, state.w, *state.nbr))).hexdigest()


def probe(tmp_path, name, aside, integrators):
    env = dict(os.environ, GRANVAL_KERNEL_CACHE=str(tmp_path / name / "kernels"),
               NUMBA_CACHE_DIR=str(tmp_path / name / "numba"), GRANVAL_COMPILE_ASIDE=aside)
    return subprocess.Popen([sys.executable, "-c", PROBE, str(HERE), *integrators], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def result(process):
    out, err = process.communicate(timeout=900)
    assert process.returncode == 0, err[-3000:]
    return json.loads(out.strip().splitlines()[-1])


def test_a_new_kernel_set_compiles_its_step_kernels_in_a_helper_to_the_same_bits(tmp_path, helper):
    """History law, all effects (walls, segments, a fixed bead, periodic axes, drag): with the helper, the fresh
    process compiles the force kernel (once: the count works), its own share of the passes (once each) and
    `advance`, but none of the helper's functions (it loads them), for Verlet and for RK2; the positions,
    velocities, spins and list after 30 steps are bitwise those of this test's own process, whose kernels were
    compiled here or loaded from its cache."""
    process = probe(tmp_path, "aside", "1", ["verlet", "rk2"])
    model = build_model(parse_scene(discharging_channel(integrator="verlet")))
    state = initial_state(model)
    advance(model, state, 30)
    aside = result(process)
    for integrator, runs in aside.items():
        compiled = runs["compiled"]
        assert compiled.get("compute_forces") == 1, compiled
        assert not HELPER[integrator] & set(compiled), (integrator, compiled)
        assert all(compiled.get(name) == 1 for name in OWN[integrator]), (integrator, compiled)
    assert aside["verlet"]["digest"] == digest(state)


def test_no_helper_where_it_is_switched_off(monkeypatch):
    monkeypatch.setenv(startup.SWITCH, "0")
    assert not startup.helper_possible()
    assert startup.compile_aside([]) is None and startup.wait_for(None) is False


class Slow:
    """A job that takes a minute to 'compile'."""
    def compile(self, signature):
        time.sleep(60)


def test_a_helper_reports_failure_and_is_stopped_when_the_process_fails(helper):
    """A helper whose job compiles says so, one whose job cannot be typed says so too (the parent then compiles
    it itself), and a block that raises stops its helper at once instead of waiting for it."""
    add = njit(lambda a, b: a + b)
    assert startup.wait_for(startup.compile_aside([(add, (1.0, 2.0))])) is True
    assert startup.wait_for(startup.compile_aside([(add, ("text", 2.0))])) is False
    t0 = time.monotonic()
    with pytest.raises(RuntimeError, match="the run failed"):
        with startup.compiling_aside([(Slow(), ())]) as pid:
            assert pid is not None
            raise RuntimeError("the run failed")
    assert time.monotonic() - t0 < 30
    with pytest.raises(ChildProcessError):
        os.waitpid(pid, 0)  # stopped and reaped: no such child any more
