"""The start of a probe script run in a fresh process: `compiled` counts Numba's compilations by function name
(a load from the disk cache is no compilation), and json and sys are imported."""

COUNTING = """
import json, sys
from collections import Counter
from numba.core import event
compiled = Counter()
class Count(event.Listener):
    def on_start(self, e):
        compiled[e.data["dispatcher"].py_func.__name__] += 1
    def on_end(self, e):
        pass
event.register("numba:compile", Count())
"""


def digest(state) -> str:
    """SHA-256 of a state's positions, velocities, spins and neighbour list."""
    import hashlib
    return hashlib.sha256(b"".join(a.tobytes() for a in (state.x, state.v, state.w, *state.nbr))).hexdigest()
