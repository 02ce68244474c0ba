"""The named groups of data the kernels take (struct of arrays), so a reader sees what a kernel touches.

Plain namedtuples, which Numba passes into compiled code as tuples with named fields; the arrays are the engine's
own (`engine.Model`, `engine.State`), never copied here. Bodies: per particle, constant during a run. Field: the
box (origin, lengths; 0 = not periodic), gravity, the drag zone. Law: the scalars of Eqs. 5-16, with dampings for
a free and for an infinite-mass partner. Contacts: the full neighbour list (row i is index[start[i]:start[i+1]]),
the force kernel's blocks (`bounds`), the entries each row tests (`tested`) and those of them the overlap test
reads (`near`, all unless `reach` is finite), `mirror` pairing the two entries of a pair of one block
(`kernels.contacts_for` builds them). Walls: plane and segment rows, each particle's candidate walls, the
particles that have any (`rows`). Springs: the tangential springs read (in), written (out) and their rates (slip,
RK2; empty = not wanted), per pair entry and per particle and wall; `pair_held` marks the entries whose spring
may hold something.
"""
from __future__ import annotations

from collections import namedtuple

Bodies = namedtuple("Bodies", "radius mass inv_mass inv_inertia fixed")
Field = namedtuple("Field", "box_lo box_len gravity drag_box drag_coefficient")
Law = namedtuple("Law", "normal_stiffness tangential_stiffness friction normal_damping normal_damping_fixed "
                        "tangential_damping tangential_damping_fixed")
Contacts = namedtuple("Contacts", "start index mirror tested_start tested bounds near_start near reach")
Walls = namedtuple("Walls", "planes segments count index rows")
Springs = namedtuple("Springs", "pair_in pair_out pair_slip wall_in wall_out wall_slip pair_held")
