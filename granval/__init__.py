"""granval: one granular scene, two DEM engines (a Numba solver and LIGGGHTS), compared.

This folder holds the ground floor (the scene and its schema, the engine-neutral physics, trajectories, file
integrity) and, above the engines, the protocol (settle, open), the studies (bench, accuracy, verify, cost) and the
command line; ARCHITECTURE.md draws the floors and tests/test_architecture_floors.py keeps them."""
import os

__version__ = "0.1.0"

# Numba's TBB layer spun forever in its shutdown here (and ran slower than OpenMP in the probe of
# docs/performance.md): prefer OpenMP, then the built-in workqueue. Must be set before numba loads.
os.environ.setdefault("NUMBA_THREADING_LAYER_PRIORITY", "omp workqueue tbb")
