"""granval: one granular scene, two DEM engines (a Numba solver and LIGGGHTS), compared.

This folder is the ground floor alone: the scene and its schema, every Scene -> Scene edit, the engine-neutral
physics, trajectories, file integrity and limits. The floors above are folders of their own, each a subpackage
of granval (pyproject's package-dir): the engines (solver/, liggghts_inputs/), the protocol (protocol/), the
studies (studies/) and the statistics (comparison/), then the reports (reports/) and the command line (cli/).
ARCHITECTURE.md draws them; tests/test_architecture_floors.py keeps every import looking down."""
import os

__version__ = "0.1.0"

# Numba's TBB layer can spin forever in its shutdown: prefer OpenMP, then the built-in workqueue
# (docs/performance.md). Must be set before numba loads.
os.environ.setdefault("NUMBA_THREADING_LAYER_PRIORITY", "omp workqueue tbb")
