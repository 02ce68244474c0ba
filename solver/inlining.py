"""How the kernels' small functions are inlined: by LLVM, at the machine-code level, not by Numba's IR inliner.

Numba's `inline="always"` copies a function's IR into every caller and types it again there: a cold kernel set
spends much of its compile copying and retyping `laws.contact` for the pair loop and again for the walls. `forceinline=True` compiles the function once, on its own, and marks it LLVM's
`alwaysinline`: LLVM pastes it into each caller before it optimises, so the constant arguments (`tangential`,
`variant`) still fold away and the pair loop is still vectorised (the same instructions, the same bits). A law
that reads no switch (all of `laws.py`) is then compiled once per machine, not once per kernel set.

NumPy's error model: a division by zero gives inf or nan instead of raising. Inside a threaded loop Numba compiles
with it anyway, and a function inlined there must not bring the other model's zero checks along: a branch out of
the pair loop stops LLVM from vectorising it.
"""
from __future__ import annotations

from numba import njit


def inlined(function):
    """`function` as a Numba function that LLVM always inlines into its callers (NumPy's error model, cached)."""
    return njit(cache=True, forceinline=True, error_model="numpy")(function)
