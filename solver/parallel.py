"""Threads in the solver: Numba's `parallel` option for the kernels (the `prange` loops only), and how many
threads a scene's steps run on.

`parallel=True` also turns every NumPy expression of a kernel (an `np.zeros`, `a.max()`, `box_len > 0.0`) into a
parallel loop of its own, and each is outlined and compiled as a function: seconds of compile time for a few
microseconds of work per call. The kernels thread only where they say so, with `prange`, and the rest stays
serial.

Every scene runs the threaded kernels, small ones on one thread. Numba compiles the outlined body of a `prange`
loop with `noalias` on its arrays, and that is what lets LLVM vectorise the contact loop: a serial copy of the same
kernels stays scalar. Below PARALLEL_FROM particles a pass is too short to share: there the pool's start for each
pass costs what a second thread saves.
"""
from __future__ import annotations

from contextlib import contextmanager

import numba

PARALLEL_FROM = 1000


def prange_only():
    """The `parallel=` value for `numba.njit`: the prange loops threaded and nothing else.

    A new dict per call: Numba consumes the dict it is given (it pops the keys)."""
    return dict(prange=True, numpy=False, comprehension=False, reduction=False, inplace_binop=False, setitem=False,
                stencil=False, fusion=False)


@contextmanager
def threads_for(count: int):
    """Numba's thread count for the steps of a scene of `count` particles: one below PARALLEL_FROM, else as set."""
    if count >= PARALLEL_FROM or numba.get_num_threads() == 1:
        yield
        return
    keep = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        yield
    finally:
        numba.set_num_threads(keep)
