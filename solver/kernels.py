"""The compiled kernels: forces (Eqs. 3-18) and time integration (Section 2.3), specialised on a scene's Effects.

This file is a template. `granval.solver.specialise.kernels_for(effects)` writes a copy of it with the switches
below set to the scene's values and imports that copy; Numba then folds the disabled branches away (a frictionless
scene computes no torque, a scene without walls has no wall loop, one without a drag zone no drag, one without
fixed particles never asks whether a partner is one) and caches the machine code of each copy on disk. Imported as
it is, the template has every effect switched on.

Integrators: velocity Verlet as LIGGGHTS' fix nve/sphere (half kick, drift, forces, half kick) and the paper's RK2
(Heun). The neighbour list is rebuilt whenever a particle has moved 0.45 skin (LIGGGHTS' laws: 0.5, as LIGGGHTS); periodic coordinates are wrapped and
image counts kept. Between rebuilds Verlet's overlap test reads only the entries that can touch (`nearer`).

The energy budget: every force evaluation also fills `energy` (per particle: the elastic energy of its own
contacts, the power its dashpots, static friction and drag dissipate, the spring energy the Coulomb cap removed),
and `advance` accumulates the dissipated energy in `budget` with the integrator's own quadrature (trapezoid over
Verlet's steps, Heun's two stages), so the budget closes at the integrator's order. None of it feeds back into
the motion: the trajectory is bitwise the same with or without it.
"""
import math

import numpy as np
from numba import njit, prange

from granval.solver.data import Contacts, Springs, Walls
from granval.solver.geometry import minimum_image, near_image, plane_contact, segment_contact, wall_candidates
from granval.solver.inlining import inlined
from granval.solver.laws import LIGGGHTS, PAPER, contact, released_spring
from granval.solver.neighbours import (balanced_blocks, list_gaps, max_displacement_squared, near_entries,
                                       twin_entries)
from granval.solver.parallel import prange_only

# --- switches (rewritten per scene by specialise.py) ---
TANGENTIAL = 2      # 0 none, 1 static (Eq. 16), 2 history (Eqs. 12-15), 3 staticcap (Eq. 16 capped)
VARIANT = 0         # 0 paper, 1 liggghts, 2 lammps
INTEGRATOR = 0      # 0 velocity Verlet, 1 RK2
ROTATION = True
WALLS = True
PERIODIC = True
DRAG = True
GRAVITY = True
FIXED = True        # fixed particles (rough walls); without them the pair loop loads no partner's kind and
                    # selects no fixed-partner values
# --- end of switches ---

HISTORY = TANGENTIAL == 2
TRACK_SLIP = HISTORY and INTEGRATOR == 1  # RK2 averages the springs' rate over its two stages
PREDICT = VARIANT == PAPER  # the paper's laws see a full-step velocity, not Verlet's half step
# LIGGGHTS' laws damp with the velocities the springs integrate (Verlet's half step): every caller passes the same
# arrays twice then, and reading one of them lets the compiler share the two sliding velocities of `laws.contact`
SAME_DASH = not PREDICT
RK2 = INTEGRATOR == 1
# a pair of free particles of one block is tested and evaluated once, at the earlier row, for both particles
# (`compute_forces`); with history its spring's second copy, in the later row, is written through that row's
# entry for the pair (`contacts.mirror`, searched at every rebuild: `neighbours.twin_entries`), by RK2's
# evaluations and by Verlet's `advance` (`mirror_springs`). The other laws keep no springs and need no search
MIRROR = HISTORY
# LIGGGHTS 3.8 keeps a pair's spring when its contact ends and zeroes it only at the next neighbour-list rebuild
# if the pair did not touch at the last evaluation: a pair that parts and touches again in between starts from
# the old spring (measured against LIGGGHTS: docs/liggghts.md). The "liggghts" laws do the same under Verlet, and
# rebuild when LIGGGHTS does (a particle moved half the skin). The other laws zero a spring as its contact ends.
STALE = VARIANT == LIGGGHTS and HISTORY and not RK2
# of the skin: the displacement that makes a rebuild due. LIGGGHTS tests it on the positions a step ends with and
# rebuilds the list there, before the next step's drift (`advance`, LATE; measured on the flow bed: its rebuilds
# come at those steps, each from the positions of the step before). With springs kept across partings the
# rebuild's step shows in the forces; the other laws see no difference, and rebuild after the drift
REBUILD_AT = 0.5 if STALE else 0.45
LATE = STALE


# budget: dissipated energy (cumulative), dissipation rate of the last force evaluation, elastic energy at it
DISSIPATED, RATE, ELASTIC = 0, 1, 2
# what `compute_forces` evaluates (the bench's profile takes the parts apart; a run wants all)
PAIRS, BODY_AND_WALLS, ALL = 1, 2, 3


# the pair pass works on blocks of particles, so its per-contact buffers stay in cache; a pair of free particles
# of one block is evaluated once, so the larger the block, the more of them (bench bed: 42 % of the contacts with
# 128 particles, 84 % with 512, 93 % with 1024), but two threads need two blocks to share: as many blocks as
# half the particles between these bounds make, an even count, cut to equal work (`block_count`,
# `neighbours.balanced_blocks`)
SMALLEST_BLOCK, LARGEST_BLOCK = 128, 1024
# what the contact pass leaves per evaluated entry, summed by the particle pass: force (3), n x F_t (3, whose
# lever the particle pass applies, i's and, for a pair of the block, the partner's), the energy terms (elastic,
# power, cap loss), the updated spring (3) and its rate (3, RK2), and half the overlap for the "liggghts" levers
# (R - overlap/2). Every further row is a further store in the vectorised loop: three more (each side's torque)
# kept LLVM from vectorising it
TORQUE, ENERGY, SPRING = 3, 6, 9
SLIP = 12 if HISTORY else 9
HALF_OVERLAP = SLIP + 3 if TRACK_SLIP else SLIP
SHIFTED_LEVERS = ROTATION and VARIANT == LIGGGHTS   # the lever R - overlap/2 (paper, lammps: R)
RESULTS = HALF_OVERLAP + 1 if SHIFTED_LEVERS else HALF_OVERLAP


@njit(cache=True, parallel=prange_only())
def compute_forces(x, v, w, v_dash, w_dash, bodies, contacts, walls, springs, law, field, dt_shear, force, torque,
                   energy, parts=ALL):
    """Force and torque on every free particle (Eqs. 3-18), springs into pair_out / wall_out.

    The particles go in blocks of consecutive particles (`contacts.bounds`: of about equal work, `contacts_for`;
    one thread per block), each through three passes over its rows of the full neighbour list: `overlap_test`
    keeps the entries that touch among those the rows test (in list order; the springs of contacts that just
    ended are released), `pair_contact` evaluates them with no branch on the overlap, so the compiler vectorises
    it, and `particle_sums` adds, per particle, its body forces and its contacts in list order. A pair of free
    particles of one block is tested and evaluated once, at the earlier row: the pair is bitwise antisymmetric
    (`pair_contact`: from the partner's side the force and the spring are the exact negatives, n x F_t and the
    energy shares the same), so the sums give the partner the negated force and spring and its own torque; a
    pair across blocks, or with a fixed particle, is evaluated from each free side. A second loop adds the
    candidate walls (`wall_row`). Each block's sums are its own, in an order fixed by the list and the blocks
    (which depend on the list and the positions it was built at, not on the threads): no atomics, the same bits
    for any thread count.
    Springs integrate (v, w); dashpots, static friction and drag see (v_dash, w_dash), which may be the same
    arrays (for the "liggghts" laws they must be: `SAME_DASH`; drag alone still reads v_dash). energy[i] (elastic
    energy, dissipated power, spring energy removed by the cap) gets particle i's share: half of each pair with a
    free partner, all of a contact with an infinite-mass one.
    pair_out and pair_slip get the entries that touch and those whose contact just ended, nothing else: where
    pair_in is zero they must hold zeros on entry (pair_out is pair_in, a copy of it, or zeros). Of a pair of one
    block, Verlet's kernels write the earlier row's spring only; `mirror_springs` writes the later row's copy.
    """
    # the springs go to the passes as plain arrays: written through a namedtuple inside the threaded (prange)
    # loop, Numba 0.6x lost the writes and every spring stayed zero (tests/solver/test_solver_springs_parallel.py)
    pair_in, pair_out, pair_slip, wall_in, wall_out, wall_slip, pair_held = springs
    radius, mass, index, box_len = bodies.radius, bodies.mass, contacts.index, field.box_len
    # a fixed partner is told by its zero inverse mass: loading the boolean `fixed` keeps the loop scalar
    inv_mass = bodies.inv_mass
    vd, wd = (v, w) if SAME_DASH else (v_dash, w_dash)
    bounds = contacts.bounds
    for b in prange(bounds.shape[0] - 1):
        i0, i1 = bounds[b], bounds[b + 1]
        size = contacts.near_start[i1] - contacts.near_start[i0] if parts & PAIRS else 0
        # np.empty and loops, not np.zeros or min(): each NumPy or builtin function compiles as a function of its
        # own, and again for each kind of caller (a threaded loop is one): 63 of them in a cold kernel set
        kept = np.empty((2, size), np.int64)  # the touching entries: entry, its particle
        ends = np.empty(i1 - i0 + 1, np.int64)
        released = np.empty(i1 - i0, np.float64)
        for li in range(i1 - i0):
            ends[li] = 0
            released[li] = 0.0
        ends[i1 - i0] = 0
        n_eval = 0
        if parts & PAIRS:
            n_eval = overlap_test(i0, i1, x, v, w, bodies, contacts, pair_in, pair_out, pair_held, law, field,
                                  dt_shear, kept, ends, released)
        results = np.empty((RESULTS, n_eval), np.float64)
        # vectorised: only scalars inside, and the entries in a dense array read in order (an array handed to a
        # function in here is reference-counted on every pass, and positions read through a list of them keep
        # the loop scalar)
        for q in range(np.uint64(n_eval)):
            k, i = np.uint64(kept[0, q]), np.uint64(kept[1, q])  # unsigned: no wraparound code per lane
            j = np.uint64(index[k])
            sx = sy = sz = 0.0
            if HISTORY:
                sx, sy, sz = pair_in[k, 0], pair_in[k, 1], pair_in[k, 2]
            res = pair_contact(
                (x[i, 0] - x[j, 0], x[i, 1] - x[j, 1], x[i, 2] - x[j, 2]), (box_len[0], box_len[1], box_len[2]),
                radius[i], radius[j], mass[i], mass[j], FIXED and inv_mass[j] == 0.0,
                (v[i, 0] - v[j, 0], v[i, 1] - v[j, 1], v[i, 2] - v[j, 2]),
                (w[i, 0], w[i, 1], w[i, 2]), (w[j, 0], w[j, 1], w[j, 2]),
                (vd[i, 0] - vd[j, 0], vd[i, 1] - vd[j, 1], vd[i, 2] - vd[j, 2]),
                (wd[i, 0], wd[i, 1], wd[i, 2]), (wd[j, 0], wd[j, 1], wd[j, 2]), (sx, sy, sz), law, dt_shear)
            results[0, q], results[1, q], results[2, q] = res[0], res[1], res[2]
            if ROTATION:
                results[TORQUE, q], results[TORQUE + 1, q], results[TORQUE + 2, q] = res[3], res[4], res[5]
                if SHIFTED_LEVERS:
                    results[HALF_OVERLAP, q] = res[15]
            results[ENERGY, q], results[ENERGY + 1, q], results[ENERGY + 2, q] = res[6], res[7], res[8]
            if HISTORY:
                results[SPRING, q], results[SPRING + 1, q], results[SPRING + 2, q] = res[9], res[10], res[11]
            if TRACK_SLIP:
                results[SLIP, q], results[SLIP + 1, q], results[SLIP + 2, q] = res[12], res[13], res[14]
        particle_sums(i0, i1, x, v_dash, bodies, field, contacts, kept, ends, released, results,
                      pair_out, pair_slip, force, torque, energy, parts)
    # the walls in a loop of their own: the few particles near a wall (a third in a bed) do not make the pair loop
    # carry the wall code (inlined beside it, it keeps the pair loop from vectorising); the sums' order stays body,
    # pairs, walls, so the bits are those of one loop
    if WALLS and parts & BODY_AND_WALLS:
        # over the particles with candidate walls only: over all of them, the threads' halves held unequal
        # shares of the wall work wherever the particles' order follows the height (1,000-bead bed: 61 % in one)
        for q in prange(walls.rows.shape[0]):
            i = walls.rows[q]
            f = wall_row(i, x, v, w, v_dash, w_dash, bodies, walls, wall_in, wall_out, wall_slip, law, dt_shear)
            force[i, 0] += f[0]
            force[i, 1] += f[1]
            force[i, 2] += f[2]
            if ROTATION:
                torque[i, 0] += f[3]
                torque[i, 1] += f[4]
                torque[i, 2] += f[5]
            energy[i, 0] += f[6]
            energy[i, 1] += f[7]
            energy[i, 2] += f[8]


@inlined
def body_force(i, x, v_dash, bodies, field):
    """Gravity and, inside the drag zone, Eq. 18: F = -c |v| v with c = m |g| / v_terminal^2; (F, drag power)."""
    mi = bodies.mass[i]
    fx = fy = fz = power = 0.0
    if GRAVITY:
        fx = mi * field.gravity[0]
        fy = mi * field.gravity[1]
        fz = mi * field.gravity[2]
    if DRAG:
        # selects, not a branch: the drag is computed for every bead and kept where one boolean says so (`&`, not
        # a chained `and`, which leaves reference counting of the box array in the particle loop); each value
        # is kept exactly, so the forces are those of the branch
        box = field.drag_box
        inside = ((box[0] <= x[i, 0]) & (x[i, 0] <= box[3]) & (box[1] <= x[i, 1]) & (x[i, 1] <= box[4])
                  & (box[2] <= x[i, 2]) & (x[i, 2] <= box[5]))
        speed2 = v_dash[i, 0] ** 2 + v_dash[i, 1] ** 2 + v_dash[i, 2] ** 2
        c = mi * field.drag_coefficient * math.sqrt(speed2)
        dx, dy, dz = fx - c * v_dash[i, 0], fy - c * v_dash[i, 1], fz - c * v_dash[i, 2]
        fx = dx if inside else fx
        fy = dy if inside else fy
        fz = dz if inside else fz
        power = c * speed2 if inside else power
    return fx, fy, fz, power


@inlined
def separation(i, j, x, box_len):
    """x_i - x_j, the minimum image where the box is periodic."""
    dx = x[i, 0] - x[j, 0]
    dy = x[i, 1] - x[j, 1]
    dz = x[i, 2] - x[j, 2]
    if PERIODIC:
        dx = minimum_image(dx, box_len[0])
        dy = minimum_image(dy, box_len[1])
        dz = minimum_image(dz, box_len[2])
    return dx, dy, dz


@inlined
def block_count(n):
    """How many blocks the force kernel takes n particles in: as many as blocks of half of them, within
    SMALLEST_BLOCK..LARGEST_BLOCK, would make, rounded up to an even count (two threads take equal numbers). It
    depends on n alone, not on the threads, so the bits depend on neither."""
    half = n // 2  # selects, as min() and max() give them (see compute_forces)
    half = half if half > SMALLEST_BLOCK else SMALLEST_BLOCK
    size = half if half < LARGEST_BLOCK else LARGEST_BLOCK
    count = (n + size - 1) // size
    return count + count % 2 if count > 1 else 1


@inlined
def scattered(i, j, i1, inv_mass, twin, k):
    """Whether entry k (i lists j) is a pair of one block evaluated once, at i's row, for both: j a free particle
    of the block with a later row (and, with MIRROR, its entry for the pair known)."""
    inside = (j > i) & (j < i1)
    if FIXED:
        inside = inside & (inv_mass[j] != 0.0)
    if MIRROR:
        inside = inside & (twin[k] >= 0)
    return inside


# overlap_test and particle_sums are called, not inlined: inlined beside the contact loop (they take arrays), they
# kept the compiler from vectorising it
@njit(cache=True)
def overlap_test(i0, i1, x, v, w, bodies, contacts, pair_in, pair_out, pair_held, law, field, dt_shear, kept,
                 ends, released):
    """The touching entries among the tested entries of the rows of particles i0..i1-1 (`contacts.near`: a pair
    of free particles of one block is tested at the earlier row only, and only where it can touch, `nearer`), in
    list order, into `kept` (entry, particle) with each row's end in `ends`; returns their number. An entry that
    does not touch has no force; one whose spring still held something (the contact just ended) is released
    (`release_ended`). The entries are written whether they touch or not, and the count advances by the test's
    outcome: no branch that a contact pattern could mispredict. No spring is written here: the springs of entries
    that neither touch nor just ended are zero already in pair_out (it is pair_in, a copy of it, or zeros), and
    the few ended contacts are released after the loop.
    A spring can hold something only where its entry touched at the last evaluation: with `pair_held` kept (one
    byte per tested entry, set here to the test's outcome), an entry is a candidate where it held and no longer
    touches, and `release_ended` skips the candidates whose spring is zero, so the released set is the same as
    from reading every spring (the bits too), for a byte read per entry instead of 24."""
    radius, fixed, index, tested = bodies.radius, bodies.fixed, contacts.index, contacts.near
    tested_start = contacts.near_start
    count = 0
    n_ended = np.int64(0)  # not Literal[int](0): one signature of release_ended
    ended = np.empty(tested_start[i1] - tested_start[i0] if HISTORY else 0, np.int64)
    flagged = pair_held.shape[0] > 0
    # particle i's values and the box in locals, the arrays read with unsigned indices (no wraparound code for a
    # negative one), the entry and the row's bounds unsigned too: the loop's arrays do not spill its registers
    lx, ly, lz = field.box_len[0], field.box_len[1], field.box_len[2]
    for i in range(i0, i1):
        ends[i - i0] = count
        if FIXED and fixed[i]:
            continue
        ri = radius[i]
        xi, yi, zi = x[i, 0], x[i, 1], x[i, 2]
        for t in range(np.uint64(tested_start[i]), np.uint64(tested_start[i + 1])):
            k = tested[t]
            ju = np.uint64(index[np.uint64(k)])
            dx, dy, dz = xi - x[ju, 0], yi - x[ju, 1], zi - x[ju, 2]
            if PERIODIC:
                dx = minimum_image(dx, lx)
                dy = minimum_image(dy, ly)
                dz = minimum_image(dz, lz)
            r2 = dx * dx + dy * dy + dz * dz
            rj = radius[ju]
            rsum = ri + rj
            touches = r2 < rsum * rsum
            slot = np.uint64(count)
            kept[0, slot] = k
            kept[1, slot] = i
            count += 1 if touches else 0
            if HISTORY:  # a spring that still holds something on an entry that no longer touches: it just ended
                if flagged:
                    held = pair_held[k] != 0
                    pair_held[k] = touches
                else:
                    held = holds(pair_in, k)
                ended[n_ended] = k
                n_ended += 1 if held and not touches else 0
    ends[i1 - i0] = count
    if HISTORY:
        release_ended(i0, i1, x, v, w, bodies, contacts, pair_in, pair_out, law, field, dt_shear, ended, n_ended,
                      released)
    return count


@inlined
def release_ended(i0, i1, x, v, w, bodies, contacts, pair_in, pair_out, law, field, dt_shear, ended, n_ended,
                  released):
    """The contacts of the block that ended since the last evaluation (tested entries, in list order): what each
    spring held is lost (`laws.released_spring`, half of it booked on each side of a free pair, both halves here
    for a pair of the block evaluated once) and the spring zeroed, both copies. Apart from the test's loop, so
    that its rare work does not weigh on every entry."""
    radius, fixed, twin = bodies.radius, bodies.fixed, contacts.mirror
    e = 0
    for i in range(i0, i1):
        ri = radius[i]
        while e < n_ended and ended[e] < contacts.start[i + 1]:
            k = ended[e]
            e += 1
            if not holds(pair_in, k):
                continue  # it touched, but its spring held nothing (`pair_held` marks the touching entries)
            j = contacts.index[k]
            dx, dy, dz = separation(i, j, x, field.box_len)
            r = math.sqrt(dx * dx + dy * dy + dz * dz)
            rj = radius[j]
            ci, cj = (ri, rj) if VARIANT != LIGGGHTS else (0.5 * (ri + r - rj), 0.5 * (rj + r - ri))
            share = 1.0 if fixed[j] else 0.5
            lost = share * released_spring(
                law.tangential_stiffness, pair_in[k, 0], pair_in[k, 1], pair_in[k, 2], dx / r, dy / r, dz / r,
                v[i, 0] - v[j, 0], v[i, 1] - v[j, 1], v[i, 2] - v[j, 2], ci * w[i, 0] + cj * w[j, 0],
                ci * w[i, 1] + cj * w[j, 1], ci * w[i, 2] + cj * w[j, 2], dt_shear)
            released[i - i0] += lost
            if not STALE:  # LIGGGHTS' spring waits for the rebuild (`drop_parted`); its energy is booked here
                pair_out[k, 0] = pair_out[k, 1] = pair_out[k, 2] = 0.0
            if scattered(i, j, i1, bodies.inv_mass, twin, k):
                released[j - i0] += lost
                m = twin[k]
                if not STALE:
                    pair_out[m, 0] = pair_out[m, 1] = pair_out[m, 2] = 0.0


@njit(cache=True)
def particle_sums(i0, i1, x, v_dash, bodies, field, contacts, kept, ends, released, results, pair_out, pair_slip,
                  force, torque, energy, parts):
    """Per particle of the block: its body forces, what the earlier rows of the block gave it, then its own
    touching entries in list order; the springs back to their entries. An entry of a pair of the block evaluated
    once (`scattered`) gives the partner the opposite force (times -1: exact), the same n x F_t (the torque -c n x
    F_t with the partner's lever, Eq. 4) and the same energy shares; its sums take them when its row comes. With
    RK2 it writes the partner's spring too (the opposite one; Verlet's waits for `mirror_springs`). The order of
    every sum is fixed by the list and the block: the same bits for any thread count."""
    radius, inv_mass, index, twin = bodies.radius, bodies.inv_mass, contacts.index, contacts.mirror
    given = np.empty((i1 - i0, 9), np.float64)  # from the earlier rows: force, torque, energy terms
    for li in range(i1 - i0):  # zeroed here: np.zeros would compile two functions more (see compute_forces)
        for c in range(9):
            given[li, c] = 0.0
    for row in range(i0, i1):
        i = np.uint64(row)  # unsigned: no wraparound code (`row` keeps the sign for the comparisons)
        li = np.uint64(row - i0)
        if FIXED and bodies.fixed[i]:
            force[i, 0] = force[i, 1] = force[i, 2] = 0.0
            energy[i, 0] = energy[i, 1] = energy[i, 2] = 0.0
            continue
        fx = fy = fz = power = 0.0
        if parts & BODY_AND_WALLS:
            fx, fy, fz, power = body_force(i, x, v_dash, bodies, field)
        fx += given[li, 0]
        fy += given[li, 1]
        fz += given[li, 2]
        tx, ty, tz = given[li, 3], given[li, 4], given[li, 5]
        elastic = given[li, 6]
        power += given[li, 7]
        loss = released[li] + given[li, 8]
        ri = radius[i]
        for q in range(np.uint64(ends[li]), np.uint64(ends[li + np.uint64(1)])):
            k = np.uint64(kept[0, q])
            j = index[k]
            gx, gy, gz = results[0, q], results[1, q], results[2, q]
            fx += gx
            fy += gy
            fz += gz
            cx = cy = cz = half = 0.0
            if ROTATION:
                cx, cy, cz = results[TORQUE, q], results[TORQUE + 1, q], results[TORQUE + 2, q]
                half = results[HALF_OVERLAP, q] if SHIFTED_LEVERS else 0.0
                lever = ri - half if SHIFTED_LEVERS else ri
                tx -= lever * cx
                ty -= lever * cy
                tz -= lever * cz
            e0, e1, e2 = results[ENERGY, q], results[ENERGY + 1, q], results[ENERGY + 2, q]
            elastic += e0
            power += e1
            loss += e2
            if HISTORY:
                pair_out[k, 0] = results[SPRING, q]
                pair_out[k, 1] = results[SPRING + 1, q]
                pair_out[k, 2] = results[SPRING + 2, q]
            if TRACK_SLIP and pair_slip.shape[0] > 0:  # empty: the caller does not want the rates
                pair_slip[k, 0] = results[SLIP, q]
                pair_slip[k, 1] = results[SLIP + 1, q]
                pair_slip[k, 2] = results[SLIP + 2, q]
            if scattered(row, j, i1, inv_mass, twin, k):
                lj = np.uint64(j - i0)
                given[lj, 0] -= gx
                given[lj, 1] -= gy
                given[lj, 2] -= gz
                if ROTATION:
                    rj = radius[np.uint64(j)]
                    lever_j = rj - half if SHIFTED_LEVERS else rj
                    given[lj, 3] -= lever_j * cx
                    given[lj, 4] -= lever_j * cy
                    given[lj, 5] -= lever_j * cz
                given[lj, 6] += e0
                given[lj, 7] += e1
                given[lj, 8] += e2
                if TRACK_SLIP:  # RK2's stages combine every entry; Verlet's copies wait for `mirror_springs`
                    m = np.uint64(twin[k])
                    pair_out[m, 0] = -results[SPRING, q]
                    pair_out[m, 1] = -results[SPRING + 1, q]
                    pair_out[m, 2] = -results[SPRING + 2, q]
                    if pair_slip.shape[0] > 0:
                        pair_slip[m, 0] = -results[SLIP, q]
                        pair_slip[m, 1] = -results[SLIP + 1, q]
                        pair_slip[m, 2] = -results[SLIP + 2, q]
        force[i, 0], force[i, 1], force[i, 2] = fx, fy, fz
        if ROTATION:
            torque[i, 0], torque[i, 1], torque[i, 2] = tx, ty, tz
        energy[i, 0], energy[i, 1], energy[i, 2] = elastic, power, loss


@njit(cache=True)
def contacts_for(start, index, fixed, gap, block=0):
    """The list (start, index) as the force kernel takes it: its blocks of particles (`bounds`: of about equal
    work by `neighbours.balanced_blocks` from the gaps where the list was built, `neighbours.list_gaps`, in
    `block_count` blocks; or of `block` particles each, if given), the entries each row tests (`tested_start`,
    `tested`: a pair of free particles of one block at the earlier row only, and with MIRROR only where the
    later row lists the pair too), and with MIRROR, per tested entry of such a pair, the later row's entry for it
    (`mirror`, else -1), which gets the spring's second copy. Built at every rebuild and when `advance` starts.
    Without MIRROR the rows are trusted to list a pair alike. The list builder's test is symmetric but for the
    rounding of a pair across a periodic face at exactly the list's cut-off, which is a skin away from touching
    (with no skin, touching by an ulp at most, where the force is at round-off level too)."""
    n = start.shape[0] - 1
    if block > 0:
        blocks = (n + block - 1) // block if n > 0 else 1
        bounds = np.empty(blocks + 1, np.int64)
        for b in range(blocks):
            bounds[b] = b * block
        bounds[blocks] = n
    else:
        bounds = balanced_blocks(start, gap, fixed, block_count(n))
    twin = twin_entries(start, index, fixed, bounds) if MIRROR else np.empty(0, np.int64)
    tested_start = np.empty(n + 1, np.int64)
    tested = np.empty(index.shape[0], np.int64)
    count = 0
    for b in range(bounds.shape[0] - 1):
        first = bounds[b]
        for i in range(first, bounds[b + 1]):
            tested_start[i] = count
            for k in range(start[i], start[i + 1]):
                j = index[k]
                later = (j >= first) & (j < i) & (not fixed[j])  # a pair tested at j's row
                if MIRROR:
                    later = later & (twin[k] >= 0)
                tested[count] = k
                count += 0 if later else 1
    tested_start[n] = count
    kept = np.empty(count, np.int64)  # a loop, not tested[:count].copy(): one compiled function fewer
    for t in range(count):
        kept[t] = tested[t]
    return Contacts(start, index, twin, tested_start, kept, bounds, tested_start, kept, np.inf)


@inlined
def pair_contact(d, box, ri, rj, mi, mj, partner_fixed, vr, wi, wj, dr, di, dj, spring, law, dt_shear):
    """The contact of a touching list entry, particle i and its partner j, from scalars and tuples of them (x_i -
    x_j before the minimum image, the box lengths, radii, masses, v_i - v_j, both spins, the same for the dashpots'
    state, the spring): force on i (3), n x F_t (3: the torque being -c_i times it on i, -c_j on j), i's share
    of the energy terms (3, j's the same), the updated spring (3), its rate (3, RK2) and half the overlap (for
    the "liggghts" levers c = R - overlap/2).

    Evaluated from i's side: separation x_i - x_j, n from j to i. From j's side every input is the exact negative
    (or the same value: m*, |F_n|, the lever sum c_i w_i + c_j w_j), and IEEE arithmetic rounds -a as -(a), so j's
    entry gives bitwise the opposite force and its own torque, and its spring copy stays bitwise -s: the two copies
    of a pair never drift apart. Written without branches (the partner's kind is a select), so the loop over the
    kept entries is vectorised; vector arithmetic rounds as scalar arithmetic does, so the bits are the same.
    """
    dx, dy, dz = d
    if PERIODIC:  # selects: the coordinates are near the box (engine.check_near_box), and the loop is vectorised
        dx = near_image(dx, box[0])
        dy = near_image(dy, box[1])
        dz = near_image(dz, box[2])
    r = math.sqrt(dx * dx + dy * dy + dz * dz)
    inv_r = 1.0 / r  # one division for the three components of n
    overlap = (ri + rj) - r
    half_overlap = 0.5 * overlap
    # a fixed particle has infinite mass; a pair with a free partner is counted by both: each side books half.
    # The partner's kind picks its values by weights of exactly 0 and 1 (a*1 + b*0 is a, bit for bit): a branch
    # or a select on it keeps the compiler from vectorising the loop
    fixed_weight = 1.0 * partner_fixed
    free_weight = 1.0 - fixed_weight
    m_eff = free_weight * (mi * mj / (mi + mj)) + fixed_weight * mi
    damping_n = free_weight * law.normal_damping + fixed_weight * law.normal_damping_fixed
    damping_t = free_weight * law.tangential_damping + fixed_weight * law.tangential_damping_fixed
    share = free_weight * 0.5 + fixed_weight
    wx = wy = wz = dwx = dwy = dwz = 0.0
    ci = cj = 0.0
    if ROTATION:
        if VARIANT != LIGGGHTS:
            ci, cj = ri, rj
        else:
            ci, cj = ri - half_overlap, rj - half_overlap
        wx, wy, wz = ci * wi[0] + cj * wj[0], ci * wi[1] + cj * wj[1], ci * wi[2] + cj * wj[2]
        if SAME_DASH:
            dwx, dwy, dwz = wx, wy, wz
        else:
            dwx, dwy, dwz = ci * di[0] + cj * dj[0], ci * di[1] + cj * dj[1], ci * di[2] + cj * dj[2]
    res = contact(TANGENTIAL, VARIANT, dx * inv_r, dy * inv_r, dz * inv_r, overlap, vr[0], vr[1], vr[2], wx, wy, wz,
                  dr[0], dr[1], dr[2], dwx, dwy, dwz, m_eff, law.normal_stiffness, damping_n,
                  law.tangential_stiffness, damping_t, law.friction, spring[0], spring[1], spring[2], dt_shear)
    # Eq. 4: -c_i n x F_t on i, -c_j n x F_t on j (the sign and the levers are the particle pass's: a pair of one
    # block is evaluated once for both sides)
    return (res[0], res[1], res[2], res[3], res[4], res[5], share * res[12], share * res[13], share * res[14],
            res[6], res[7], res[8], res[9], res[10], res[11], half_overlap)


# the walls' two helpers keep Numba's inliner (`wall_row`)
@njit(cache=True, inline="always")
def wall_contact(i, x, radius, walls, wall):
    """(overlap, n) of particle i with wall `wall`: planes first, then segments (`geometry`)."""
    n_planes = walls.planes.shape[0]
    if wall < n_planes:
        return plane_contact(x[i, 0], x[i, 1], x[i, 2], radius, walls.planes[wall])
    return segment_contact(x[i, 0], x[i, 1], x[i, 2], radius, walls.segments[wall - n_planes])


# Numba's inliner, not LLVM's (`inlining.inlined`), for it and `wall_contact`: pasted into the threaded loop as IR,
# their reads are that loop's (whose arrays Numba marks noalias); LLVM's copies, compiled on their own, are not
@njit(cache=True, inline="always")
def wall_row(i, x, v, w, v_dash, w_dash, bodies, walls, wall_in, wall_out, wall_slip, law, dt_shear):
    """Particle i's contacts with its candidate walls, each an infinite-mass partner at the closest wall point
    (Section 2.2), through the same `contact` as the pairs: (force (3), torque (3), elastic, power, cap loss)."""
    k_t, mu = law.tangential_stiffness, law.friction
    vd, wd = (v, w) if SAME_DASH else (v_dash, w_dash)
    ri = bodies.radius[i]
    mi = bodies.mass[i]
    fx = fy = fz = tx = ty = tz = 0.0
    elastic = power = loss = 0.0
    for q in range(walls.count[i]):
        wall = walls.index[i, q]
        overlap, nx, ny, nz = wall_contact(i, x, ri, walls, wall)
        if overlap <= 0.0:
            if HISTORY:
                sx, sy, sz = wall_in[i, wall, 0], wall_in[i, wall, 1], wall_in[i, wall, 2]
                if sx != 0.0 or sy != 0.0 or sz != 0.0:  # the contact just ended
                    ci = ri if VARIANT != LIGGGHTS else ri - 0.5 * overlap
                    loss += released_spring(k_t, sx, sy, sz, nx, ny, nz, v[i, 0], v[i, 1], v[i, 2],
                                            ci * w[i, 0], ci * w[i, 1], ci * w[i, 2], dt_shear)
                wall_out[i, wall, 0] = wall_out[i, wall, 1] = wall_out[i, wall, 2] = 0.0
            if TRACK_SLIP and wall_slip.shape[0] > 0:
                wall_slip[i, wall, 0] = wall_slip[i, wall, 1] = wall_slip[i, wall, 2] = 0.0
            continue
        wx = wy = wz = dwx = dwy = dwz = 0.0
        ci = 0.0
        if ROTATION:
            ci = ri if VARIANT != LIGGGHTS else ri - 0.5 * overlap
            wx, wy, wz = ci * w[i, 0], ci * w[i, 1], ci * w[i, 2]
            dwx, dwy, dwz = ci * wd[i, 0], ci * wd[i, 1], ci * wd[i, 2]
        sx = sy = sz = 0.0
        if HISTORY:
            sx, sy, sz = wall_in[i, wall, 0], wall_in[i, wall, 1], wall_in[i, wall, 2]
        res = contact(TANGENTIAL, VARIANT, nx, ny, nz, overlap, v[i, 0], v[i, 1], v[i, 2], wx, wy, wz,
                      vd[i, 0], vd[i, 1], vd[i, 2], dwx, dwy, dwz, mi, law.normal_stiffness,
                      law.normal_damping_fixed, k_t, law.tangential_damping_fixed, mu, sx, sy, sz, dt_shear)
        fx += res[0]
        fy += res[1]
        fz += res[2]
        if ROTATION:
            tx -= ci * res[3]
            ty -= ci * res[4]
            tz -= ci * res[5]
        if HISTORY:
            wall_out[i, wall, 0], wall_out[i, wall, 1], wall_out[i, wall, 2] = (
                res[6], res[7], res[8])
        if TRACK_SLIP and wall_slip.shape[0] > 0:
            wall_slip[i, wall, 0], wall_slip[i, wall, 1], wall_slip[i, wall, 2] = (
                res[9], res[10], res[11])
        elastic += res[12]
        power += res[13]
        loss += res[14]
    return fx, fy, fz, tx, ty, tz, elastic, power, loss


@njit(cache=True)
def repeat_forces(n, parts, x, v, w, bodies, contacts, walls, springs, law, field, force, torque, energy):
    """`compute_forces` n times over with only `parts` (PAIRS, BODY_AND_WALLS or ALL), for `granval bench`'s
    profile: one call from Python, so the time is the kernel's own. Compiled only when the bench first calls it."""
    for _ in range(n):
        compute_forces(x, v, w, v, w, bodies, contacts, walls, springs, law, field, 0.0, force, torque, energy,
                       parts)


@njit(cache=True)
def touching(x, bodies, start, index, field):
    """How many list entries are contacts (overlap > 0) right now (the bench divides the pair work by it)."""
    count = 0
    for i in range(x.shape[0]):
        for k in range(start[i], start[i + 1]):
            j = index[k]
            dx, dy, dz = separation(i, j, x, field.box_len)
            rsum = bodies.radius[i] + bodies.radius[j]
            if dx * dx + dy * dy + dz * dz < rsum * rsum:
                count += 1
    return count


@inlined
def wrap_one(i, x, image, box_lo, box_len):
    """Particle i back into the periodic box, its image counts kept."""
    for a in range(3):
        if box_len[a] > 0.0:
            while x[i, a] >= box_lo[a] + box_len[a]:
                x[i, a] -= box_len[a]
                image[i, a] += 1
            while x[i, a] < box_lo[a]:
                x[i, a] += box_len[a]
                image[i, a] -= 1


@njit(cache=True)
def wrap_periodic(x, image, fixed, box_lo, box_len):
    for i in range(x.shape[0]):
        if not fixed[i]:
            wrap_one(i, x, image, box_lo, box_len)


# serial: it closes the last step of each call of `advance` (the steps' own kicks are in `kick_drift`), and a
# threaded loop would compile as a function of its own, at every cold start, for once per call
@njit(cache=True)
def half_kick(v, w, force, torque, bodies, h):
    for i in range(v.shape[0]):
        if bodies.fixed[i]:
            continue
        for a in range(3):
            v[i, a] += h * force[i, a] * bodies.inv_mass[i]
            if ROTATION:
                w[i, a] += h * torque[i, a] * bodies.inv_inertia[i]


CHUNKS = 64  # blocks of the fused pass; each keeps its own largest displacement (a max: order-free)


@njit(cache=True, parallel=prange_only())
def kick_drift(dt, x, v, w, image, force, torque, bodies, field, x_built, v_eval, w_eval, close):
    """The first half of a Verlet step in one pass over the particles (one thread per block of particles):
    with `close`, the last half kick of the step before (`half_kick`: its forces are this step's first), then
    half kick, drift, periodic wrap, the predicted full-step velocity of the "paper" dashpots, and the largest
    squared displacement since the last rebuild. Per particle the same operations as the separate passes, in the
    same order, so the results are bitwise those of the serial loops."""
    n = x.shape[0]
    h = 0.5 * dt
    inv_mass, inv_inertia, fixed = bodies.inv_mass, bodies.inv_inertia, bodies.fixed
    box_lo, box_len = field.box_lo, field.box_len
    worst = np.empty(CHUNKS, np.float64)  # every chunk writes its own
    for c in prange(CHUNKS):
        largest = 0.0  # in a register: a running max kept in worst[c] chained every particle through memory
        for i in range(np.uint64(c * n // CHUNKS), np.uint64((c + 1) * n // CHUNKS)):
            if FIXED and fixed[i]:
                if PREDICT:
                    for a in range(3):
                        v_eval[i, a] = v[i, a]
                        if ROTATION:
                            w_eval[i, a] = w[i, a]
                continue
            for _ in range(2 if close else 1):  # the step before's closing half kick, then this step's
                for a in range(3):
                    v[i, a] += h * force[i, a] * inv_mass[i]
                    if ROTATION:
                        w[i, a] += h * torque[i, a] * inv_inertia[i]
            for a in range(3):
                x[i, a] += dt * v[i, a]
            if PERIODIC:
                wrap_one(i, x, image, box_lo, box_len)
            if PREDICT:
                for a in range(3):
                    v_eval[i, a] = v[i, a] + h * force[i, a] * inv_mass[i]
                    if ROTATION:
                        w_eval[i, a] = w[i, a] + h * torque[i, a] * inv_inertia[i]
            dx = minimum_image(x[i, 0] - x_built[i, 0], box_len[0])
            dy = minimum_image(x[i, 1] - x_built[i, 1], box_len[1])
            dz = minimum_image(x[i, 2] - x_built[i, 2], box_len[2])
            d2 = dx * dx + dy * dy + dz * dz
            largest = d2 if d2 > largest else largest  # a select, as max() gives it, without compiling max()
        worst[c] = largest
    most = 0.0
    for c in range(CHUNKS):
        most = worst[c] if worst[c] > most else most
    return most


@njit(cache=True)
def walls_for(x_built, bodies, planes, segments, skin):
    """The walls with each particle's candidates (`wall_candidates`) for the list built at x_built, and the
    particles that have any."""
    count, index = wall_candidates(x_built, bodies.radius, bodies.fixed, planes, segments, skin)
    n_rows = 0
    for i in range(count.shape[0]):
        n_rows += 1 if count[i] > 0 else 0
    rows = np.empty(n_rows, np.int64)
    n_rows = 0
    for i in range(count.shape[0]):
        if count[i] > 0:  # a fixed particle has none
            rows[n_rows] = i
            n_rows += 1
    return Walls(planes, segments, count, index, rows)


@njit(cache=True)
def advance(n_steps, dt, x, v, w, image, force, torque, bodies, nbr, x_built, wall_shear, planes, segments,
            field, law, skin, scratch, budget, drifted=False):
    """Advance up to n_steps; returns (the steps done, whether the list is due for a rebuild). A step that finds a
    particle moved REBUILD_AT skin since the list was built stops the call: Verlet's after its kick and drift (they
    are done, its forces are not; LATE: before it begins, as LIGGGHTS), Heun's before it begins. The caller rebuilds the list (`engine.rebuild`) and
    calls again, with `drifted` for Verlet, whose first step then goes on from its forces. Done here, the rebuild
    would link the whole list builder into this function, which compiles last and on one core at a cold start.

    The wall candidates are recomputed from x_built (the positions of the last rebuild, part of the State), so a
    resumed run sees the very lists an uninterrupted one did. `budget` (DISSIPATED, RATE, ELASTIC) is carried
    in the State too: Verlet's trapezoid needs the dissipation rate of the step before.
    """
    trigger = (REBUILD_AT * skin) ** 2
    v_eval, w_eval = scratch[0], scratch[1]
    no_slip = np.empty((0, 3), np.float64)
    no_wall_slip = np.empty((0, 0, 3), np.float64)
    walls = walls_for(x_built, bodies, planes, segments, skin)
    energy = np.empty((x.shape[0], 3), np.float64)  # every evaluation writes each row (`particle_sums`)
    if STALE:  # a spring may outlive its contact: what counts is whether the entry touches where forces last were
        held = touching_entries(x, bodies.radius, field.box_len, nbr[0], nbr[1])
    else:
        held = held_springs(nbr[2]) if not RK2 else np.empty(0, np.uint8)  # Heun's stages read the springs
    gap = list_gaps(x_built, bodies.radius, field.box_len, nbr[0], nbr[1])
    contacts = contacts_for(nbr[0], nbr[1], bodies.fixed, gap)
    # Verlet's overlap test reads only the entries that can touch (`nearer`); Heun's second stage is evaluated
    # at positions no displacement test has seen, so it tests them all
    filtering = (not RK2) and skin > 0.0
    chosen_at, chosen_moved = 0, 0.0  # when the entries were last chosen, and the displacement then
    if filtering:
        chosen_moved = math.sqrt(max_displacement_squared(x, x_built, bodies.fixed, field.box_len))
        contacts = nearer(contacts, gap, held, chosen_moved, NEAR_ROOM * skin)
    done, due = n_steps, False
    # LATE: the displacement of the positions the last step ended with (at the call's start: the state's)
    before = max_displacement_squared(x, x_built, bodies.fixed, field.box_len) if LATE else 0.0
    for step in range(n_steps):
        if not RK2:
            if LATE and before > trigger:
                # LIGGGHTS' rebuild: from the positions the step before ended with, before this step's drift (its
                # last half kick done first), the springs of pairs that did not touch there dropped
                if step > 0:
                    half_kick(v, w, force, torque, bodies, 0.5 * dt)
                drop_parted(nbr[2], held)
                done, due = step, True
                break
            # a step's last half kick is done by the next step's first pass (one pass over the particles, one
            # start of the threads fewer), the last step's here
            if step > 0 or not drifted:
                worst = kick_drift(dt, x, v, w, image, force, torque, bodies, field, x_built, v_eval, w_eval,
                                   step > 0)
                before = worst
                if worst > trigger and not LATE:
                    done, due = step, True
                    break
                moved = math.sqrt(worst)
                if filtering and 2.0 * moved + NEAR_MARGIN * skin >= contacts.reach:
                    # room for the displacements to grow as fast as they did since the last choice: a choice
                    # costs about as much as testing a skin's width of gaps once, so the room that costs least
                    # per step is sqrt(2 skin x the displacement's growth per step)
                    rate = (moved - chosen_moved) / (step + 1 - chosen_at)
                    room = math.sqrt(2.0 * skin * rate) if rate > 0.0 else 0.0
                    least = NEAR_ROOM * skin
                    contacts = nearer(contacts, gap, held, moved, room if room > least else least)
                    chosen_at, chosen_moved = step + 1, moved
            if PREDICT:
                vv, ww = v_eval, w_eval if ROTATION else w
            else:
                vv, ww = v, w
            springs = Springs(nbr[2], nbr[2], no_slip, wall_shear, wall_shear, no_wall_slip, held)
            compute_forces(x, v, w, vv, ww, bodies, contacts, walls, springs, law, field, dt,
                           force, torque, energy)
            elastic, power, loss = energy_sums(energy)
            # the trapezoid rule over the step, as Verlet's two half kicks weigh the forces at its two ends; the
            # slider's work over the step counts as a rate too (loss / dt), else the frames lag by half its step
            rate = power + loss / dt
            budget[DISSIPATED] += 0.5 * dt * (budget[RATE] + rate)
            budget[RATE] = rate
            budget[ELASTIC] = elastic
            if step == n_steps - 1:
                half_kick(v, w, force, torque, bodies, 0.5 * dt)
        else:
            if max_displacement_squared(x, x_built, bodies.fixed, field.box_len) > trigger:
                done, due = step, True
                break
            heun_step(dt, x, v, w, image, force, torque, bodies, nbr, contacts, wall_shear, walls, field, law, energy,
                      budget)
    if MIRROR and not RK2:
        mirror_springs(contacts, nbr[2])  # the state as the caller (and its rebuild) sees it holds both copies
    return done, due


# the entries the overlap test reads are those whose gap at the list's build was under `reach`: twice the
# particles' largest displacement when they were chosen, and room for it to grow (at least NEAR_ROOM skin); they
# are chosen again once twice the displacement plus a margin (the rounding of the gaps and displacements: 1e-6
# skin, against errors of 1e-16 m) reaches `reach`
NEAR_ROOM, NEAR_MARGIN = 1.0 / 64.0, 1e-6


@njit(cache=True)
def nearer(contacts, gap, held, moved, room):
    """`contacts` whose overlap test reads only the entries that can touch while no particle is further than
    `moved` + room / 2 from where it was when the list was built (`neighbours.near_entries`: a gap closes by at
    most twice the largest displacement). The entries left out are not touching, so the kept entries, their order
    and every bit are those of testing all of them."""
    reach = 2.0 * moved + room
    near_start, near = near_entries(contacts.tested_start, contacts.tested, gap, held, reach)
    return Contacts(contacts.start, contacts.index, contacts.mirror, contacts.tested_start, contacts.tested,
                    contacts.bounds, near_start, near, reach)


@njit(cache=True)
def mirror_springs(contacts, springs):
    """The later row's copy of the spring of each pair of one block evaluated once (`contacts.mirror`): minus the
    earlier row's, as evaluating it from its own side gives (`pair_contact`), and a spring that holds nothing
    zero there too (+0.0, as a release or a new entry leaves it).

    Verlet's steps write only the earlier copy: the later one is read by no step (its row never tests the pair),
    only by the list's rebuild, which carries springs by entry, and by whoever holds the state after `advance`.
    So `advance` writes the copies before each rebuild and before it returns: once per rebuild and per call, not
    once per step (each step's scattered stores into the later rows). RK2
    writes both copies in every evaluation, since its stages combine every entry."""
    twin = contacts.mirror
    for k in range(np.uint64(twin.shape[0])):
        m = twin[k]
        if m > np.int64(k):  # the earlier row's entry: its twin lies in a later row
            mu = np.uint64(m)
            if holds(springs, k):
                springs[mu, 0] = -springs[k, 0]
                springs[mu, 1] = -springs[k, 1]
                springs[mu, 2] = -springs[k, 2]
            else:  # not -0.0
                springs[mu, 0] = springs[mu, 1] = springs[mu, 2] = 0.0


@njit(cache=True)
def touching_entries(x, radius, box_len, start, index):
    """`Springs.pair_held` of the "liggghts" laws: 1 where an entry's pair touches at x (the test of
    `overlap_test`), which at the start of `advance` are the positions of the last evaluation or of the rebuild."""
    held = np.empty(index.shape[0], np.uint8)
    for i in range(start.shape[0] - 1):
        for k in range(start[i], start[i + 1]):
            j = index[k]
            dx, dy, dz = x[i, 0] - x[j, 0], x[i, 1] - x[j, 1], x[i, 2] - x[j, 2]
            if PERIODIC:
                dx = minimum_image(dx, box_len[0])
                dy = minimum_image(dy, box_len[1])
                dz = minimum_image(dz, box_len[2])
            rsum = radius[i] + radius[j]
            held[k] = (dx * dx + dy * dy + dz * dz) < rsum * rsum
    return held


@njit(cache=True)
def drop_parted(springs, held):
    """Before a rebuild, LIGGGHTS' way: the springs of entries that did not touch at the last evaluation are
    zeroed (their energy was booked as the contact ended), those that did are carried into the new list."""
    for k in range(held.shape[0]):
        if held[k] == 0:
            springs[k, 0] = springs[k, 1] = springs[k, 2] = 0.0


@njit(cache=True)
def held_springs(shear):
    """`Springs.pair_held` for springs as they are: 1 where an entry's spring holds something (none without
    history). Built at every rebuild and when `advance` starts, so a resumed run keeps the same marks."""
    held = np.empty(shear.shape[0] if HISTORY else 0, np.uint8)
    for k in range(held.shape[0]):
        held[k] = holds(shear, k)
    return held


@inlined
def holds(springs, k):
    """Whether spring k holds something (-0.0 counts as zero): the one test the marks and the release share."""
    return (springs[k, 0] != 0.0) | (springs[k, 1] != 0.0) | (springs[k, 2] != 0.0)


@njit(cache=True)
def increment_work(trial, capped, rate):
    """sum (trial - capped) . rate over all springs (flattened): nonzero only where the cap acted."""
    t, c, r = trial.ravel(), capped.ravel(), rate.ravel()
    total = 0.0
    for q in range(t.shape[0]):
        total += (t[q] - c[q]) * r[q]
    return total


@njit(cache=True)
def energy_sums(energy):
    """(elastic energy, dissipated power, energy removed by the cap), summed in particle order."""
    elastic = power = loss = 0.0
    for i in range(energy.shape[0]):
        elastic += energy[i, 0]
        power += energy[i, 1]
        loss += energy[i, 2]
    return elastic, power, loss


@njit(cache=True)
def heun_step(dt, x, v, w, image, force, torque, bodies, nbr, contacts, wall_shear, walls, field, law, energy,
              budget):
    """y_{n+1} = y_n + dt/2 (f(y_n) + f(y_n + dt f(y_n))); springs integrate v_t the same way, and so does the
    dissipated energy (the power of the two stages; the cap's losses at both as they happen)."""
    inv_mass, inv_inertia, fixed = bodies.inv_mass, bodies.inv_inertia, bodies.fixed
    x0, v0, w0 = x.copy(), v.copy(), w.copy()
    shear = nbr[2]
    # the stages read the springs themselves: a flag kept from stage 1 would not cover stage 2's springs
    no_held = np.zeros(0, np.uint8)
    # zeros: the kernel writes a spring (and its rate) only where a contact is or has just ended
    stage_shear, slip1, slip2 = np.zeros_like(shear), np.zeros_like(shear), np.zeros_like(shear)
    # zeros, not empty: the kernel writes only the candidate walls' entries (the others are zero springs)
    wall_stage, wall_slip1, wall_slip2 = (np.zeros_like(wall_shear), np.zeros_like(wall_shear),
                                          np.zeros_like(wall_shear))
    # stage 1 at y_n: the stored springs, projected and capped, without increment
    compute_forces(x0, v0, w0, v0, w0, bodies, contacts, walls,
                   Springs(shear, stage_shear, slip1, wall_shear, wall_stage, wall_slip1, no_held), law, field, 0.0,
                   force, torque, energy)
    _, power1, loss1 = energy_sums(energy)
    f1, t1 = force.copy(), torque.copy()
    for i in range(x.shape[0]):
        if fixed[i]:
            continue
        for a in range(3):
            x[i, a] = x0[i, a] + dt * v0[i, a]
            v[i, a] = v0[i, a] + dt * f1[i, a] * inv_mass[i]
            if ROTATION:
                w[i, a] = w0[i, a] + dt * t1[i, a] * inv_inertia[i]
    if HISTORY:
        stage_shear += dt * slip1
        wall_stage += dt * wall_slip1
        trial, wall_trial = stage_shear.copy(), wall_stage.copy()
    compute_forces(x, v, w, v, w, bodies, contacts, walls,
                   Springs(stage_shear, stage_shear, slip2, wall_stage, wall_stage, wall_slip2, no_held), law, field,
                   0.0,
                   force, torque, energy)
    elastic2, power2, loss2 = energy_sums(energy)
    if HISTORY:
        # stage 2 saw the increment dt * slip1 already in its springs: the slider's work over it is
        # `laws.spring_loss` with that increment, which differs from what the kernel counted by this much. Each
        # pair's spring is held twice (once per side, `pair_contact`), so its share is half.
        loss2 -= 0.5 * law.tangential_stiffness * dt * (0.5 * pair_increment_work(trial, stage_shear, slip1,
                                                                                   nbr, fixed)
                                                         + increment_work(wall_trial, wall_stage, wall_slip1))
    budget[DISSIPATED] += 0.5 * dt * (power1 + power2) + loss1 + loss2
    budget[RATE] = power2
    budget[ELASTIC] = elastic2  # at the predictor: the engine evaluates a frame's own (`engine.elastic_energy`)
    vs, ws = v.copy(), w.copy()
    for i in range(x.shape[0]):
        if fixed[i]:
            continue
        for a in range(3):
            x[i, a] = x0[i, a] + 0.5 * dt * (v0[i, a] + vs[i, a])
            v[i, a] = v0[i, a] + 0.5 * dt * (f1[i, a] + force[i, a]) * inv_mass[i]
            if ROTATION:
                w[i, a] = w0[i, a] + 0.5 * dt * (t1[i, a] + torque[i, a]) * inv_inertia[i]
    if HISTORY:
        shear[:] = stage_shear + 0.5 * dt * (slip2 - slip1)
        wall_shear[:] = wall_stage + 0.5 * dt * (wall_slip2 - wall_slip1)
    if PERIODIC:
        wrap_periodic(x, image, fixed, field.box_lo, field.box_len)


@njit(cache=True)
def pair_increment_work(trial, capped, rate, nbr, fixed):
    """`increment_work` over the list entries, an entry with a fixed partner counted twice (it has no second copy,
    so that halving the sum counts every pair once)."""
    start, index = nbr[0], nbr[1]
    total = 0.0
    for i in range(start.shape[0] - 1):
        for k in range(start[i], start[i + 1]):
            weight = 2.0 if fixed[index[k]] else 1.0
            for a in range(3):
                total += weight * (trial[k, a] - capped[k, a]) * rate[k, a]
    return total
