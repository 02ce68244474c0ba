"""Numba's `parallel` option for the solver's threaded kernels: the `prange` loops only.

`parallel=True` also turns every NumPy expression of a kernel (an `np.zeros`, `a.max()`, `box_len > 0.0`) into a
parallel loop of its own, and each is outlined and compiled as a function: seconds of compile time for a few
microseconds of work per call. The kernels thread only where they say so, with `prange`, and the rest stays serial:
a cold `build_neighbours` compiled in 12 s instead of 15 s (the same list, the same rebuild time).
"""
from __future__ import annotations


def prange_only(enabled: bool = True):
    """The `parallel=` value for `numba.njit`: the prange loops threaded and nothing else, or False.

    A new dict per call: Numba consumes the dict it is given (it pops the keys)."""
    if not enabled:
        return False
    return dict(prange=True, numpy=False, comprehension=False, reduction=False, inplace_binop=False, setitem=False,
                stencil=False, fusion=False)
