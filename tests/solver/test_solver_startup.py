"""A new kernel set compiles on two cores (solver/startup.py): the helper and this process share one queue of
jobs, each job is compiled by one of them, the helper's work is really loaded, not compiled again, and the steps
are bitwise those of kernels compiled in one process.

The probe is a fresh process with empty kernel and Numba caches, so nothing is loaded from an earlier test."""
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numba
import numpy as np
import pytest

from compile_count import COUNTING, digest
from energy_scenes import discharging_channel
from granval.scene import parse_scene
from granval.solver import startup
from granval.solver.engine import advance, build_model, initial_state

HERE = Path(__file__).parents[1]

PROBE = COUNTING + """
sys.path.insert(0, sys.argv[1])
from energy_scenes import discharging_channel
from granval.scene import parse_scene
from granval.solver import startup
from granval.solver.engine import advance, build_model, initial_state
from compile_count import digest
out = {}
for integrator in sys.argv[2:]:
    compiled.clear()
    model = build_model(parse_scene(discharging_channel(integrator=integrator)))
    state = initial_state(model)
    advance(model, state, 30)
    specialised = [name for name in startup.last.jobs  # defined in the set, not imported by it
                   if getattr(getattr(model.kernels, name, None), "__module__", None) == model.kernels.__name__]
    out[integrator] = dict(compiled=dict(compiled), digest=digest(state), jobs=startup.last.jobs,
                           helper=startup.last.helper_jobs, specialised=specialised, pid=startup.last.pid)
print(json.dumps(out))
"""

@pytest.fixture
def helper():
    """A helper must be possible in CI (Linux, two cores: fail, never skip); elsewhere its absence skips."""
    if not startup.helper_possible():
        if os.environ.get("CI"):
            pytest.fail("CI is set but no compile helper is possible here (needs Linux and two cores, "
                        f"{startup.SWITCH} not 0)")
        pytest.skip("no compile helper here (needs Linux and two cores)")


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
    """History law, all effects (walls, segments, a fixed bead, periodic axes, drag), Verlet then RK2 in one fresh
    process: the helper took some of the jobs, and no job was compiled twice (the helper's are loaded, not
    compiled here; a job's argument types are those of the real call, else its function compiles again here).
    Each job of the kernel set is compiled exactly once, by one process or the other; a function the sets share
    (the list builder, the list's gaps, Heun's displacement test) at most once, and one that an earlier set
    compiled here is no job of a later one (RK2's set finds them compiled). `advance` compiles here, once. The positions,
    velocities, spins and list after 30 steps are bitwise those of this test's own process, whose kernels were
    compiled here or loaded from its cache."""
    process = probe(tmp_path, "aside", "1", ["verlet", "rk2"])
    model = build_model(parse_scene(discharging_channel(integrator="verlet")))
    state = initial_state(model)
    advance(model, state, 30)
    aside = result(process)
    for integrator, runs in aside.items():
        compiled, helper_jobs = runs["compiled"], set(runs["helper"])
        assert runs["pid"] is not None and "compute_forces" in runs["jobs"], runs
        for name in runs["jobs"]:
            times = compiled.get(name, 0) + (name in helper_jobs)
            assert times == 1 if name in runs["specialised"] else times <= 1, (integrator, name, runs)
        assert compiled.get("advance") == 1, (integrator, compiled)
    assert "max_displacement_squared" not in aside["rk2"]["jobs"], aside["rk2"]  # Verlet's `advance` compiled it
    assert aside["verlet"]["helper"], aside["verlet"]  # the first set has seconds of work for each side
    assert aside["verlet"]["digest"] == digest(state)


def test_every_job_is_taken_once_by_one_process_or_the_other(helper):
    """Four jobs of a second each: the two processes take two each (neither waits for the other: the helper starts
    within the second), every job is compiled exactly once, and the helper names the ones it took."""
    jobs = [(Timed(f"job{k}", 1.0), ()) for k in range(4)]
    shared = startup.compile_shared(jobs)
    assert startup.finish(shared) is True
    here = {job.name for job, _ in jobs if job.compiled_here}
    assert here.isdisjoint(shared.helper_jobs) and here | set(shared.helper_jobs) == {f"job{k}" for k in range(4)}
    assert len(here) == 2 and len(shared.helper_jobs) == 2, (here, shared.helper_jobs)


def test_no_helper_where_it_is_switched_off(monkeypatch):
    monkeypatch.setenv(startup.SWITCH, "0")
    assert not startup.helper_possible()
    shared = startup.compile_shared([(Timed("here", 0.0), ())])
    assert shared.pid is None and shared.helper_jobs == [] and startup.finish(shared) is False


class Timed:
    """A dispatcher stand-in whose compile takes `seconds`; in the helper it fails instead where `fails_in_helper`,
    in this process it raises where `fails_here`."""
    def __init__(self, name, seconds, fails_in_helper=False, fails_here=False):
        self.name, self.seconds, self.parent = name, seconds, os.getpid()
        self.fails_in_helper, self.fails_here, self.compiled_here = fails_in_helper, fails_here, False
        self.py_func = lambda: None
        self.py_func.__name__ = name
        self.overloads = {}  # none compiled yet

    def compile(self, signature):
        if os.getpid() != self.parent:
            if self.fails_in_helper:
                raise TypeError("cannot be typed")
        elif self.fails_here:
            raise RuntimeError("the run failed")
        time.sleep(self.seconds)
        self.compiled_here = os.getpid() == self.parent


def test_a_helper_reports_failure_and_is_stopped_when_the_process_fails(helper, monkeypatch):
    """A helper whose job cannot be typed says so and names no job (this process compiles what is missing when it
    calls it), and a failure in this process stops its helper at once instead of waiting for it."""
    shared = startup.compile_shared([(Timed("a", 1.0, fails_in_helper=True), ()),
                                     (Timed("b", 1.0, fails_in_helper=True), ())])
    assert startup.finish(shared) is False and shared.helper_jobs == []
    stopped = []
    stop = startup.stop
    monkeypatch.setattr(startup, "stop", lambda pid: (stopped.append(pid), stop(pid)))
    t0 = time.monotonic()
    with pytest.raises(RuntimeError, match="the run failed"):
        startup.compile_shared([(Timed("slow", 60.0, fails_here=True), ()),
                                (Timed("slower", 60.0, fails_here=True), ())])
    assert time.monotonic() - t0 < 30
    assert len(stopped) == 1 and stopped[0] is not None
    with pytest.raises(ChildProcessError):
        os.waitpid(stopped[0], 0)  # stopped and reaped: no such child any more


def test_a_job_compiled_here_already_is_no_job():
    """A shared function an earlier kernel set compiled for these types is left out of a later set's jobs (else
    the process that took it would report work it did not do), one for new types is kept."""
    @numba.njit
    def twice(a):
        return 2.0 * a

    twice(np.zeros(3))
    jobs = [(twice, (np.zeros(3),)), (twice, (np.zeros((2, 2)),))]
    left = startup.left_to_compile(jobs)
    assert len(left) == 1 and left[0][1][0].ndim == 2
