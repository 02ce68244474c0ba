"""The named groups of data the kernels take, so a reader sees what a kernel touches (struct of arrays, grouped).

Plain namedtuples: Numba passes them into compiled code as tuples with named fields (no Python objects in the hot
loops). The arrays are the engine's own (`engine.Model`, `engine.State`); nothing here copies them.

  Bodies    per particle, constant during a run: radius, mass, inverse mass and moment of inertia, fixed flag
  Field     the box and the body forces: periodic origin and lengths (0 = not periodic), gravity, the drag zone
  Law       the contact parameters of Eqs. 5-16 (scalars): stiffnesses, friction, the dampings for a free partner
            and for an infinite-mass one (a fixed particle or a wall)
  Contacts  the full neighbour list (`neighbours.build_neighbours`): row i is start[i]:start[i+1] of index; its
            blocks of consecutive particles for the force kernel (block b is bounds[b]..bounds[b+1]-1, of about
            equal work: `neighbours.balanced_blocks`); the entries each row tests
            (tested[tested_start[i]:tested_start[i+1]]: a pair of free particles of one block at the earlier row
            only) and, with history, `mirror` (`neighbours.twin_entries`) pairing such a pair's two entries, so
            that both copies of its spring are written (by RK2's evaluations, by `kernels.mirror_springs` for
            Verlet; `kernels.contacts_for` builds it all); of the tested entries, those the overlap test reads
            (near[near_start[i]:near_start[i+1]], in list order), all of them unless `reach` is finite: then those
            that can touch while no particle is further than reach / 2 from where the list was built
            (`neighbours.near_entries`, `kernels.advance`)
  Walls     plane and segment rows (`geometry`), per particle the walls it can reach before the next rebuild, and
            the particles that have any (`rows`, in order: the wall loop's threads share them, not all particles)
  Springs   the tangential springs read (in), written (out) and their rates (slip, RK2 only; empty = not wanted),
            per list entry (pair) and per particle and wall (wall); `pair_held` (one byte per list entry, empty = not
            kept) marks the entries whose spring may hold something: kept by Verlet's steps (`kernels.advance`) on
            the entries the overlap test reads (`Contacts.near`), so it reads a byte per entry, not three doubles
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
