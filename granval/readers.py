"""What other programs need to read a run: MDAnalysis's H5MD reader and the SI metre.

A run is H5MD with SI units (`granval.trajectory`). MDAnalysis 2.11's `H5MDReader` reads it, but its table of
H5MD length units stops at the femtometre-to-nanometre range of molecular dynamics: it knows `m s-1` and `s` and
refuses `m`. `teach_mdanalysis_si()` adds the metre (1 m = 1e10 Angstrom) to that table and to MDAnalysis' unit
factors, after which the reader opens a run with unit conversion on (MDAnalysis then works in Angstrom and ps).
"""
from __future__ import annotations

METRES_PER_ANGSTROM = 1e-10


def teach_mdanalysis_si():
    """Let MDAnalysis' H5MDReader convert lengths given in metres (H5MD unit `m`); idempotent."""
    from MDAnalysis import units
    from MDAnalysis.coordinates.H5MD import H5MDReader
    units.lengthUnit_factor.setdefault("m", METRES_PER_ANGSTROM)   # lengths per Angstrom, as the table holds them
    H5MDReader._unit_translation["length"].setdefault("m", "m")
