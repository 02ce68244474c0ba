"""granval: one granular scene, two DEM engines (a Numba solver and LIGGGHTS), compared."""
import os

__version__ = "0.1.0"

# Numba's TBB layer spun forever in its shutdown here (and ran slower than OpenMP in the probe of
# docs/performance.md): prefer OpenMP, then the built-in workqueue. Must be set before numba loads.
os.environ.setdefault("NUMBA_THREADING_LAYER_PRIORITY", "omp workqueue tbb")
