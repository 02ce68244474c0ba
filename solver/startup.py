"""A kernel set new to this machine compiled on two cores at once.

Numba compiles one function at a time in a process (a global lock), so a new scene's kernels took 25-31 s on one
core, about half of it Numba's own passes and half LLVM, spread over some 130 compiled functions (docs/
performance.md, "Session 13"). The two big pieces do not depend on each other: the force kernel
(`kernels.compute_forces`, compiled here by an evaluation on an empty neighbour list) and what else a Verlet step
calls (the list builder, the half kicks and drift, the rebuild). A forked helper compiles the second
into Numba's disk cache while this process compiles the first; afterwards this process loads the helper's work
from the cache, as a later run would. The machine code is the same either way, so are the bits.

The helper only compiles: it runs no kernel (so it never starts threads: a forked child of a process that
already used OpenMP must not) and leaves by `os._exit`, so nothing of the parent (buffers, atexit hooks, a test
runner) runs twice. Where it cannot help (one core, no `fork`, GRANVAL_COMPILE_ASIDE=0) or fails, this process
compiles everything itself, as before.

On a machine's first run the list builder (compiled once per machine) is new as well, and the largest piece of
the helper's work: then the helper takes the list jobs and the first pass, and this process compiles the other
passes after the force kernel (`shares`), so neither side waits long for the other.
"""
from __future__ import annotations

import os
import signal
import sys
import time
import warnings
from contextlib import contextmanager

import numba
import numpy as np

SWITCH = "GRANVAL_COMPILE_ASIDE"  # 0: compile everything in this process
PATIENCE = 180.0  # s: a helper still compiling this long after this process finished its part is stopped


def helper_possible() -> bool:
    """Whether a helper process can compile beside this one: Linux (fork), two cores or more, not switched off."""
    if os.environ.get(SWITCH, "1") == "0" or not sys.platform.startswith("linux"):
        return False
    return len(os.sched_getaffinity(0)) >= 2


def signature(*args) -> tuple:
    """Numba's argument types of a call with these values (what the compiled call will see)."""
    return tuple(numba.typeof(a) for a in args)


def compile_aside(jobs) -> int | None:
    """Fork a helper that compiles each (dispatcher, argument values) of `jobs` into Numba's disk cache and
    exits; its process id, or None where no helper can run (`helper_possible`, or the fork failed)."""
    if not helper_possible():
        return None
    try:
        with warnings.catch_warnings():  # Python 3.12 warns of fork in a process with threads: the helper runs none
            warnings.simplefilter("ignore", DeprecationWarning)
            pid = os.fork()
    except OSError:
        return None
    if pid:
        return pid
    status = 0
    try:
        compile_here(jobs)
    except BaseException:  # noqa: BLE001 - Ctrl-C, or a failure: the parent compiles whatever is missing itself
        status = 1
    finally:
        os._exit(status)


def wait_for(pid: int | None, patience: float = PATIENCE) -> bool:
    """Wait for the helper `pid` (None: nothing to wait for); True if it finished its jobs. One that is still
    compiling after `patience` seconds is stopped."""
    if pid is None:
        return False
    end = time.monotonic() + patience
    while time.monotonic() < end:
        done, status = os.waitpid(pid, os.WNOHANG)
        if done:
            return os.waitstatus_to_exitcode(status) == 0
        time.sleep(0.02)
    stop(pid)
    return False


def stop(pid: int | None):
    """Stop the helper `pid` now (this process is failing or interrupted: its work would be for nothing)."""
    if pid is not None:
        os.kill(pid, signal.SIGKILL)
        os.waitpid(pid, 0)


@contextmanager
def compiling_aside(jobs):
    """`compile_aside(jobs)` for the block: yields the helper's pid (None: no helper), waits for it at the end,
    and stops it if the block raises."""
    pid = compile_aside(jobs)
    try:
        yield pid
    except BaseException:
        stop(pid)
        raise
    wait_for(pid)


def empty_list(n: int) -> tuple:
    """A neighbour list (start, index, shear) of n particles without entries: the types of a built one."""
    return np.zeros(n + 1, np.int64), np.zeros(0, np.int64), np.zeros((0, 3))


def step_jobs(model, state, first_list) -> tuple[list, list]:
    """What a step of `kernels.advance` calls besides the force kernel, with values of the types it passes (those
    of `state`, a State of `model`), as (list jobs, pass jobs): the list builder as the engine's first build calls
    it (`first_list`: dispatcher and arguments) and the rebuild; then Verlet's passes (the fused kick and drift
    first) or Heun's displacement test, and the springs' marks. The blocks' tested entries (`kernels.contacts_for`)
    are not among them: the force kernel's evaluation here builds them. A type that differs from the real call's
    only costs that function's compile in this process (tests/test_solver_startup.py counts them)."""
    k, s, nbr = model.kernels, state, empty_list(len(state.x))
    list_jobs = [first_list, (k.rebuild, (s.x, model.bodies, model.field, model.skin, nbr, s.x_built))]
    if model.effects.integrator == 1:  # RK2 (Heun)
        from .neighbours import max_displacement_squared
        return list_jobs, [(max_displacement_squared, (s.x, s.x_built, model.fixed, model.box_len))]
    dt = model.timestep.dt
    return list_jobs, [(k.kick_drift, (dt, s.x, s.v, s.w, s.image, s.force, s.torque, model.bodies, model.field,
                                       s.x_built, s.v, s.w, True)),
                       (k.half_kick, (s.v, s.w, s.force, s.torque, model.bodies, 0.5 * dt)),
                       (k.held_springs, (nbr[2],)), (k.energy_sums, (s.force,))]


def on_disk(dispatcher) -> bool:
    """Whether Numba's disk cache holds a compiled version of `dispatcher` (its index file exists)."""
    index = getattr(getattr(getattr(dispatcher, "_cache", None), "_cache_file", None), "_index_path", None)
    return index is not None and os.path.exists(index)


def shares(list_jobs, pass_jobs) -> tuple[list, list]:
    """(the helper's jobs, this process's own), beside the force kernel. The list builder is compiled once per
    machine (it is not specialised): while it is there to load, the helper takes every job; on a machine's first
    run it is the largest piece of the helper's work (7-9 s), and this process, done with the force kernel,
    compiles the passes after the first itself."""
    builder = list_jobs[0][0]
    if builder.overloads or on_disk(builder):
        return list_jobs + pass_jobs, []
    return list_jobs + pass_jobs[:1], pass_jobs[1:]


def compile_here(jobs):
    """Compile each (dispatcher, argument values) of `jobs` in this process (the signature its values give)."""
    for dispatcher, args in jobs:
        dispatcher.compile(signature(*args))
