"""A kernel set new to this machine compiled on two cores at once.

Numba compiles one function at a time in a process (a global lock), and a new scene's kernels are some 100
compiled functions (docs/performance.md). The pieces a step calls do not depend on each other: the force kernel
(`kernels.compute_forces`), the list builder, the wall candidates, the blocks' tested entries, the Verlet passes. This process forks a helper, and the two take these jobs from one queue, the largest first, each
compiling the next job left into Numba's disk cache; afterwards this process loads the helper's work from the
cache, as a later run would. Which process compiles which job depends only on how long each took: the machine
code is the same either way, so are the bits.

A job is compiled from its argument types (`dispatcher.compile`), never run: the helper starts no threads (a
forked child of a process that already used OpenMP must not) and leaves by `os._exit`, so nothing of the parent
(buffers, atexit hooks, a test runner) runs twice. Where no helper can run (one core, no `fork`,
GRANVAL_COMPILE_ASIDE=0), this process compiles the jobs itself, and where the helper fails, this process
compiles whatever it left when it first calls it.

The queue is a pipe holding one byte per job: a read of one byte is atomic, so each job is taken by exactly one
process, without a lock. The helper names the jobs it finished through a second pipe (`Shared.helper_jobs`).
"""
from __future__ import annotations

import inspect
import os
import signal
import sys
import time
import warnings

import numba
import numpy as np
from numba.core import types

from .data import Contacts, Walls
from .neighbours import list_gaps

SWITCH = "GRANVAL_COMPILE_ASIDE"  # 0: compile everything in this process
PATIENCE = 180.0  # s: a helper still compiling this long after this process finished its part is stopped
last = None  # the Shared of this process's last shared compile, for the record (tests read who compiled what)


def helper_possible() -> bool:
    """Whether a helper process can compile beside this one: Linux (fork), two cores or more, not switched off."""
    if os.environ.get(SWITCH, "1") == "0" or not sys.platform.startswith("linux"):
        return False
    return len(os.sched_getaffinity(0)) >= 2


def signature_of(dispatcher, *args) -> tuple:
    """Numba's argument types of a call of `dispatcher` with these values, the parameters left out at their
    defaults (as a call without them is typed: the compiled version is the one that call uses)."""
    given = tuple(numba.typeof(a) for a in args)
    left = list(inspect.signature(dispatcher.py_func).parameters.values())[len(args):]
    return given + tuple(types.Omitted(p.default) for p in left)


def job_name(dispatcher) -> str:
    return dispatcher.py_func.__name__


def left_to_compile(jobs) -> list:
    """The (dispatcher, argument values) of `jobs` not compiled in this process yet: a function shared by kernel
    sets (the list's gaps, Heun's displacement test) is compiled by the first set that calls it, and a later set's
    job for it would be no work, for whichever process took it."""
    return [(dispatcher, args) for dispatcher, args in jobs
            if signature_of(dispatcher, *args) not in dispatcher.overloads]


class Shared:
    """One shared compile (`compile_shared`): the names of its jobs, the helper's process id (None: no helper)
    and, once it is done, the names of the jobs the helper compiled (`helper_jobs`; empty where it failed or took
    none)."""

    def __init__(self, jobs, pid: int | None = None, done_fd: int | None = None):
        self.jobs = [job_name(dispatcher) for dispatcher, _ in jobs]
        self.pid, self._done_fd, self.helper_jobs = pid, done_fd, []

    def collect(self, finished: bool):
        """Read the helper's report (its pipe is closed once it exited); its jobs count only if it `finished`."""
        if self._done_fd is None:
            return
        with os.fdopen(self._done_fd, "rb") as done:
            names = done.read().decode().split()
        self._done_fd = None
        self.helper_jobs = names if finished else []


def take_jobs(jobs, queue_fd: int, done=None):
    """Compile the jobs this process takes from the queue (one byte each: the job's place in `jobs`) until it is
    empty; each finished job's name to `done` (a binary file), if given."""
    while True:
        token = os.read(queue_fd, 1)
        if not token:
            return
        dispatcher, args = jobs[token[0]]
        dispatcher.compile(signature_of(dispatcher, *args))
        if done is not None:
            done.write(f"{job_name(dispatcher)} ".encode())
            done.flush()


def compile_shared(jobs) -> Shared:
    """Fork a helper; it and this process compile the (dispatcher, argument values) of `jobs` from one queue, in
    order, into Numba's disk cache, and the helper exits. Returns once this process finds the queue empty (the
    helper may still be compiling its last job: `finish` waits for it; a call of a job it has not finished would
    compile that job again here). Where no helper can run (`helper_possible`, more than 255 jobs, or the fork
    failed), this process compiles them all. Jobs compiled in this process already are left out
    (`left_to_compile`)."""
    global last
    jobs = left_to_compile(jobs)
    if not helper_possible() or len(jobs) > 255:
        compile_here(jobs)
        last = Shared(jobs)
        return last
    queue_out, queue_in = os.pipe()
    os.write(queue_in, bytes(range(len(jobs))))  # a pipe holds 64 KiB: the write does not block
    os.close(queue_in)
    done_out, done_in = os.pipe()
    try:
        with warnings.catch_warnings():  # Python 3.12 warns of fork in a process with threads: the helper runs none
            warnings.simplefilter("ignore", DeprecationWarning)
            pid = os.fork()
    except OSError:
        for fd in (done_out, done_in):
            os.close(fd)
        pid = None
    if pid == 0:
        status = 0
        try:
            os.close(done_out)
            with os.fdopen(done_in, "wb") as done:
                take_jobs(jobs, queue_out, done)
        except BaseException:  # noqa: BLE001 - Ctrl-C, or a failure: the parent compiles whatever is missing itself
            status = 1
        finally:
            os._exit(status)
    shared = last = Shared(jobs) if pid is None else Shared(jobs, pid, done_out)
    if pid is not None:
        os.close(done_in)
    try:
        take_jobs(jobs, queue_out)
    except BaseException:
        stop(shared.pid)
        shared.collect(False)
        raise
    finally:
        os.close(queue_out)
    return shared


def finish(shared: Shared, patience: float = PATIENCE) -> bool:
    """Wait for the helper of `shared` (`wait_for`) and collect the names of the jobs it compiled; True if it
    finished them."""
    finished = wait_for(shared.pid, patience)
    shared.collect(finished)
    return finished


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
        try:
            os.kill(pid, signal.SIGKILL)
            os.waitpid(pid, 0)
        except (ProcessLookupError, ChildProcessError):  # it had exited and been waited for already
            pass


def empty_list(n: int) -> tuple:
    """A neighbour list (start, index, shear) of n particles without entries: the types of a built one."""
    return np.zeros(n + 1, np.int64), np.zeros(0, np.int64), np.zeros((0, 3))


def empty_contacts(n: int) -> Contacts:
    """The list of n particles without entries as `kernels.contacts_for` gives it: the types of a built one."""
    start, index, _ = empty_list(n)
    bounds = np.array([0, n], np.int64)  # one block
    return Contacts(start, index, np.zeros(0, np.int64), start.copy(), index.copy(), bounds, start.copy(),
                    index.copy(), np.inf)


def empty_walls(model, n: int) -> Walls:
    """Walls of `model` (an engine Model) without candidates, as `kernels.walls_for` gives them for n particles."""
    room = max(1, len(model.planes) + len(model.segments))
    return Walls(model.planes, model.segments, np.zeros(n, np.int64), np.zeros((n, room), np.int64),
                 np.zeros(0, np.int64))


def step_jobs(model, state, first_list, force_call) -> list:
    """What `initial_state` and a step of `kernels.advance` call, with values of the types they pass (those of
    `state`, a State of `model`), the largest first: the force kernel (`force_call`: dispatcher and arguments),
    the list builder as the engine's first build calls it (`first_list`; the rebuild calls it so too), the wall
    candidates and the blocks' tested entries, then Verlet's passes (the fused kick and drift first), the
    entries its overlap test reads and the springs' marks, or Heun's displacement test; last the gaps of the
    list's entries (`neighbours.list_gaps`). A type that differs from the real call's only costs that function's
    compile in this process (tests/solver/test_solver_startup.py counts them)."""
    k, s, nbr = model.kernels, state, empty_list(len(state.x))
    jobs = [force_call, first_list]
    if model.effects.integrator == 1:  # RK2 (Heun)
        from .neighbours import max_displacement_squared
        passes = [(max_displacement_squared, (s.x, s.x_built, model.fixed, model.box_len))]
    else:
        dt = model.timestep.dt
        empty = empty_contacts(len(state.x))
        passes = [(k.kick_drift, (dt, s.x, s.v, s.w, s.image, s.force, s.torque, model.bodies, model.field,
                                  s.x_built, s.v, s.w, True)),
                  (k.half_kick, (s.v, s.w, s.force, s.torque, model.bodies, 0.5 * dt)),
                  (k.nearer, (empty, np.zeros(0), np.zeros(0, np.uint8), 0.0, model.skin)),  # (moved, room)
                  (k.held_springs, (nbr[2],)), (k.energy_sums, (s.force,))]
    walls = (k.walls_for, (s.x_built, model.bodies, model.planes, model.segments, model.skin))
    contacts = (k.contacts_for, (nbr[0], nbr[1], model.fixed, np.zeros(0)))
    gaps = (list_gaps, (s.x_built, model.radius, model.box_len, nbr[0], nbr[1]))
    return jobs + [walls] + passes[:1] + [contacts] + passes[1:] + [gaps]


def compile_here(jobs):
    """Compile each (dispatcher, argument values) of `jobs` in this process (the signature its values give)."""
    for dispatcher, args in jobs:
        dispatcher.compile(signature_of(dispatcher, *args))
