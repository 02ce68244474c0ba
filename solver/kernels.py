"""The compiled kernels: forces (Eqs. 3-18) and time integration (Section 2.3), specialised on a scene's Effects.

This file is a template. `granval.solver.specialise.kernels_for(effects)` writes a copy of it with the switches
below set to the scene's values and imports that copy; Numba then folds the disabled branches away (a frictionless
scene computes no torque, a scene without walls has no wall loop, one without a drag zone no drag) and caches the
machine code of each copy on disk. Imported as it is, the template has every effect switched on.

Integrators: velocity Verlet as LIGGGHTS' fix nve/sphere (half kick, drift, forces, half kick) and the paper's RK2
(Heun). The neighbour list is rebuilt whenever a particle has moved 0.45 skin; periodic coordinates are wrapped and
image counts kept.

The energy budget: every force evaluation also fills `energy` (per particle: the elastic energy of its own
contacts, the power its dashpots, static friction and drag dissipate, the spring energy the Coulomb cap removed),
and `advance` accumulates the dissipated energy in `budget` with the integrator's own quadrature (trapezoid over
Verlet's steps, Heun's two stages), so the budget closes at the integrator's order. None of it feeds back into
the motion: the trajectory is bitwise the same with or without it.
"""
import math

import numpy as np
from numba import njit, prange

from granval.solver.geometry import minimum_image, plane_contact, segment_contact
from granval.solver.laws import PAPER, contact, released_spring
from granval.solver.neighbours import build_neighbours, max_displacement_squared

# --- switches (rewritten per scene by specialise.py) ---
PARALLEL = True     # threads over particles in the force kernel
TANGENTIAL = 2      # 0 none, 1 static (Eq. 16), 2 history (Eqs. 12-15)
VARIANT = 0         # 0 paper, 1 liggghts
INTEGRATOR = 0      # 0 velocity Verlet, 1 RK2
ROTATION = True
WALLS = True
PERIODIC = True
DRAG = True
GRAVITY = True
# --- end of switches ---

HISTORY = TANGENTIAL == 2
TRACK_SLIP = HISTORY and INTEGRATOR == 1  # RK2 averages the springs' rate over its two stages
PREDICT = VARIANT == PAPER  # the paper's laws see a full-step velocity, not Verlet's half step
RK2 = INTEGRATOR == 1


# per entry: force on i, then n x F_t (torques -c n x F_t on both sides), then the overlap where c depends on it
PAIR_COLUMNS = (3 if not ROTATION else 6 if VARIANT == PAPER else 7)
# budget: dissipated energy (cumulative), dissipation rate of the last force evaluation, elastic energy at it
DISSIPATED, RATE, ELASTIC = 0, 1, 2


@njit(cache=True)
def pair_buffer(entries):
    """Scratch for the per-entry contact results (one row per neighbour-list entry)."""
    return np.empty((entries, PAIR_COLUMNS))


@njit(cache=True)
def compute_forces(x, v, w, v_dash, w_dash, radius, mass, fixed, start, index, tstart, tentry, pair, shear_in,
                   shear_out, slip_out, planes, segments, wall_shear_in, wall_shear_out, wall_slip_out,
                   box_len, gravity, drag_box, drag_coefficient, params, dt_shear, force, torque):
    """Force and torque on every free particle (Eqs. 3-18); springs written to shear_out (may be shear_in).

    Springs integrate (v, w); dashpots, static friction and drag see (v_dash, w_dash), which may be the same arrays.
    Every particle is tested against every wall; `compute_forces_listed` takes the walls from a candidate list.
    `pair` is scratch with one row per list entry (`pair_buffer`). Returns the per-particle energy terms (n, 3):
    elastic energy, dissipated power, spring energy removed by the cap.
    """
    energy = np.zeros((x.shape[0], 3))
    pair_pass(x, v, w, v_dash, w_dash, radius, mass, fixed, start, index, pair, shear_in, shear_out, slip_out,
              box_len, params, dt_shear, energy)
    particle_pass(x, v, w, v_dash, w_dash, radius, mass, fixed, start, tstart, tentry, pair, planes, segments,
                  wall_shear_in, wall_shear_out, wall_slip_out, gravity, drag_box, drag_coefficient, params,
                  dt_shear, force, torque, False, np.zeros(0, np.int64), np.zeros((0, 0), np.int64), energy)
    return energy


@njit(cache=True)
def compute_forces_listed(x, v, w, v_dash, w_dash, radius, mass, fixed, start, index, tstart, tentry, pair,
                          shear_in, shear_out, slip_out, planes, segments, wall_shear_in, wall_shear_out,
                          wall_slip_out, box_len, gravity, drag_box, drag_coefficient, params, dt_shear, force,
                          torque, wall_count, wall_index, energy):
    """`compute_forces` with the walls of particle i taken from wall_index[i, :wall_count[i]] (same order, same
    sums: the walls left out are those no contact can reach before the next rebuild, `wall_candidates`); the
    energy terms go into `energy` (n, 3)."""
    pair_pass(x, v, w, v_dash, w_dash, radius, mass, fixed, start, index, pair, shear_in, shear_out, slip_out,
              box_len, params, dt_shear, energy)
    particle_pass(x, v, w, v_dash, w_dash, radius, mass, fixed, start, tstart, tentry, pair, planes, segments,
                  wall_shear_in, wall_shear_out, wall_slip_out, gravity, drag_box, drag_coefficient, params,
                  dt_shear, force, torque, True, wall_count, wall_index, energy)


@njit(cache=True, parallel=PARALLEL)
def pair_pass(x, v, w, v_dash, w_dash, radius, mass, fixed, start, index, pair, shear_in, shear_out, slip_out,
              box_len, params, dt_shear, energy):
    """Every list entry's contact, once (threads over the particles owning the entries)."""
    for i in prange(x.shape[0]):
        pair_forces(i, x, v, w, v_dash, w_dash, radius, mass, fixed, start, index, pair, shear_in, shear_out,
                    slip_out, box_len, params, dt_shear, energy)


@njit(cache=True, parallel=PARALLEL)
def particle_pass(x, v, w, v_dash, w_dash, radius, mass, fixed, start, tstart, tentry, pair, planes, segments,
                  wall_shear_in, wall_shear_out, wall_slip_out, gravity, drag_box, drag_coefficient, params,
                  dt_shear, force, torque, listed, wall_count, wall_index, energy):
    """Per particle: body forces, the sum of its pairs' entries and its walls (threads over the particles)."""
    for i in prange(x.shape[0]):
        particle_force(i, x, v, w, v_dash, w_dash, radius, mass, fixed, start, tstart, tentry, pair, planes,
                       segments, wall_shear_in, wall_shear_out, wall_slip_out, gravity, drag_box,
                       drag_coefficient, params, dt_shear, force, torque, listed, wall_count, wall_index, energy)


@njit(cache=True)
def repeat_pass(n, which, x, v, w, radius, mass, fixed, start, index, tstart, tentry, pair, shear, planes, segments,
                wall_shear, box_len, gravity, drag_box, drag_coefficient, params, force, torque, wall_count,
                wall_index):
    """`pair_pass` (which = 0) or `particle_pass` (1) n times over, for `granval bench`'s profile: one call from
    Python, so the time is the pass's own. Compiled only when the bench first calls it."""
    energy = np.zeros((x.shape[0], 3))
    for _ in range(n):
        if which == 0:
            pair_pass(x, v, w, v, w, radius, mass, fixed, start, index, pair, shear, shear, np.zeros((0, 3)),
                      box_len, params, 0.0, energy)
        else:
            particle_pass(x, v, w, v, w, radius, mass, fixed, start, tstart, tentry, pair, planes, segments,
                          wall_shear, wall_shear, np.zeros((0, 0, 3)), gravity, drag_box, drag_coefficient, params,
                          0.0, force, torque, True, wall_count, wall_index, energy)


@njit(cache=True, inline="always")
def pair_forces(i, x, v, w, v_dash, w_dash, radius, mass, fixed, start, index, pair, shear_in, shear_out,
                slip_out, box_len, params, dt_shear, energy):
    """The contacts of particle i's list entries (each pair once): force on i and both torques into `pair`, the
    energy terms of these contacts into energy[i] (only where a contact exists: a few flops each)."""
    k_n, k_t, mu = params[0], params[1], params[2]
    mi = mass[i]
    ri = radius[i]
    elastic = power = loss = 0.0
    for k in range(start[i], start[i + 1]):
        j = index[k]
        dx = x[i, 0] - x[j, 0]
        dy = x[i, 1] - x[j, 1]
        dz = x[i, 2] - x[j, 2]
        if PERIODIC:
            dx = minimum_image(dx, box_len[0])
            dy = minimum_image(dy, box_len[1])
            dz = minimum_image(dz, box_len[2])
        r2 = dx * dx + dy * dy + dz * dz
        rsum = ri + radius[j]
        if r2 >= rsum * rsum:
            for c in range(PAIR_COLUMNS):
                pair[k, c] = 0.0
            if HISTORY:
                sx, sy, sz = shear_in[k, 0], shear_in[k, 1], shear_in[k, 2]
                if sx != 0.0 or sy != 0.0 or sz != 0.0:  # the contact just ended: what its spring held is lost
                    r = math.sqrt(r2)
                    ci, cj = (ri, radius[j]) if VARIANT == PAPER else (0.5 * (ri + r - radius[j]),
                                                                       0.5 * (radius[j] + r - ri))
                    loss += released_spring(k_t, sx, sy, sz, dx / r, dy / r, dz / r, v[i, 0] - v[j, 0],
                                            v[i, 1] - v[j, 1], v[i, 2] - v[j, 2],
                                            ci * w[i, 0] + cj * w[j, 0], ci * w[i, 1] + cj * w[j, 1],
                                            ci * w[i, 2] + cj * w[j, 2], dt_shear)
                shear_out[k, 0] = shear_out[k, 1] = shear_out[k, 2] = 0.0
            if TRACK_SLIP and slip_out.shape[0] > 0:  # RK2 adds dt * rate to every spring: zero, not stale memory
                slip_out[k, 0] = slip_out[k, 1] = slip_out[k, 2] = 0.0
            continue
        r = math.sqrt(r2)
        overlap = rsum - r
        if fixed[j]:  # a fixed particle has infinite mass
            m_eff = mi
            species = 1
        else:
            m_eff = mi * mass[j] / (mi + mass[j])
            species = 0
        wx = wy = wz = 0.0
        dwx = dwy = dwz = 0.0
        ci = cj = 0.0
        if ROTATION:
            if VARIANT == PAPER:
                ci, cj = ri, radius[j]
            else:
                ci, cj = ri - 0.5 * overlap, radius[j] - 0.5 * overlap
            wx = ci * w[i, 0] + cj * w[j, 0]
            wy = ci * w[i, 1] + cj * w[j, 1]
            wz = ci * w[i, 2] + cj * w[j, 2]
            dwx = ci * w_dash[i, 0] + cj * w_dash[j, 0]
            dwy = ci * w_dash[i, 1] + cj * w_dash[j, 1]
            dwz = ci * w_dash[i, 2] + cj * w_dash[j, 2]
        sx = sy = sz = 0.0
        if HISTORY:
            sx, sy, sz = shear_in[k, 0], shear_in[k, 1], shear_in[k, 2]
        res = contact(TANGENTIAL, VARIANT, dx / r, dy / r, dz / r, overlap,
                      v[i, 0] - v[j, 0], v[i, 1] - v[j, 1], v[i, 2] - v[j, 2], wx, wy, wz,
                      v_dash[i, 0] - v_dash[j, 0], v_dash[i, 1] - v_dash[j, 1], v_dash[i, 2] - v_dash[j, 2],
                      dwx, dwy, dwz, m_eff, k_n, params[3 + species], k_t, params[5 + species], mu,
                      sx, sy, sz, dt_shear)
        pair[k, 0], pair[k, 1], pair[k, 2] = res[0], res[1], res[2]
        if ROTATION:
            pair[k, 3], pair[k, 4], pair[k, 5] = res[3], res[4], res[5]
            if VARIANT != PAPER:
                pair[k, 6] = overlap
        if HISTORY:
            shear_out[k, 0], shear_out[k, 1], shear_out[k, 2] = res[6], res[7], res[8]
        if TRACK_SLIP and slip_out.shape[0] > 0:  # empty: the caller does not want the rates (evaluate_forces)
            slip_out[k, 0], slip_out[k, 1], slip_out[k, 2] = res[9], res[10], res[11]
        elastic += res[12]
        power += res[13]
        loss += res[14]
    energy[i, 0], energy[i, 1], energy[i, 2] = elastic, power, loss


@njit(cache=True, inline="always")
def particle_force(i, x, v, w, v_dash, w_dash, radius, mass, fixed, start, tstart, tentry, pair, planes,
                   segments, wall_shear_in, wall_shear_out, wall_slip_out, gravity, drag_box, drag_coefficient,
                   params, dt_shear, force, torque, listed, wall_count, wall_index, energy):
    """Force and torque on particle i: body forces, its pairs (own entries, then the partners' entries with the
    opposite force) and its walls. One thread sums them all in a fixed order: no atomics, any thread count.
    The drag's power and the walls' energy terms are added to energy[i] (the pair pass wrote its pairs')."""
    k_n, k_t, mu = params[0], params[1], params[2]
    n_planes = planes.shape[0]
    n_walls = n_planes + segments.shape[0]
    fx = fy = fz = 0.0
    tx = ty = tz = 0.0
    if fixed[i]:
        force[i, 0] = force[i, 1] = force[i, 2] = 0.0
        return
    mi = mass[i]
    ri = radius[i]
    if GRAVITY:
        fx = mi * gravity[0]
        fy = mi * gravity[1]
        fz = mi * gravity[2]
    if DRAG:
        if (drag_box[0] <= x[i, 0] <= drag_box[3] and drag_box[1] <= x[i, 1] <= drag_box[4]
                and drag_box[2] <= x[i, 2] <= drag_box[5]):
            # Eq. 18: F = -c |v| v with c = m |g| / v_terminal^2
            c = mi * drag_coefficient * math.sqrt(v_dash[i, 0] ** 2 + v_dash[i, 1] ** 2 + v_dash[i, 2] ** 2)
            fx -= c * v_dash[i, 0]
            fy -= c * v_dash[i, 1]
            fz -= c * v_dash[i, 2]
            energy[i, 1] += c * (v_dash[i, 0] ** 2 + v_dash[i, 1] ** 2 + v_dash[i, 2] ** 2)
    for k in range(start[i], start[i + 1]):
        fx += pair[k, 0]
        fy += pair[k, 1]
        fz += pair[k, 2]
        if ROTATION:
            c = -ri if VARIANT == PAPER else -(ri - 0.5 * pair[k, 6])
            tx += c * pair[k, 3]
            ty += c * pair[k, 4]
            tz += c * pair[k, 5]
    for q in range(tstart[i], tstart[i + 1]):
        k = tentry[q]
        fx -= pair[k, 0]
        fy -= pair[k, 1]
        fz -= pair[k, 2]
        if ROTATION:
            c = -ri if VARIANT == PAPER else -(ri - 0.5 * pair[k, 6])
            tx += c * pair[k, 3]
            ty += c * pair[k, 4]
            tz += c * pair[k, 5]
    if WALLS:
        for q in range(wall_count[i] if listed else n_walls):
            wall = wall_index[i, q] if listed else q
            if wall < n_planes:
                overlap, nx, ny, nz = plane_contact(x[i, 0], x[i, 1], x[i, 2], ri, planes[wall])
            else:
                overlap, nx, ny, nz = segment_contact(x[i, 0], x[i, 1], x[i, 2], ri,
                                                      segments[wall - n_planes])
            if overlap <= 0.0:
                if HISTORY:
                    sx, sy, sz = wall_shear_in[i, wall, 0], wall_shear_in[i, wall, 1], wall_shear_in[i, wall, 2]
                    if sx != 0.0 or sy != 0.0 or sz != 0.0:  # the contact just ended
                        ci = ri if VARIANT == PAPER else ri - 0.5 * overlap
                        energy[i, 2] += released_spring(k_t, sx, sy, sz, nx, ny, nz, v[i, 0], v[i, 1], v[i, 2],
                                                        ci * w[i, 0], ci * w[i, 1], ci * w[i, 2], dt_shear)
                    wall_shear_out[i, wall, 0] = 0.0
                    wall_shear_out[i, wall, 1] = 0.0
                    wall_shear_out[i, wall, 2] = 0.0
                if TRACK_SLIP and wall_slip_out.shape[0] > 0:
                    wall_slip_out[i, wall, 0] = 0.0
                    wall_slip_out[i, wall, 1] = 0.0
                    wall_slip_out[i, wall, 2] = 0.0
                continue
            wx = wy = wz = 0.0
            dwx = dwy = dwz = 0.0
            ci = 0.0
            if ROTATION:
                ci = ri if VARIANT == PAPER else ri - 0.5 * overlap
                wx, wy, wz = ci * w[i, 0], ci * w[i, 1], ci * w[i, 2]
                dwx, dwy, dwz = ci * w_dash[i, 0], ci * w_dash[i, 1], ci * w_dash[i, 2]
            sx = sy = sz = 0.0
            if HISTORY:
                sx, sy, sz = wall_shear_in[i, wall, 0], wall_shear_in[i, wall, 1], wall_shear_in[i, wall, 2]
            res = contact(TANGENTIAL, VARIANT, nx, ny, nz, overlap, v[i, 0], v[i, 1], v[i, 2], wx, wy, wz,
                          v_dash[i, 0], v_dash[i, 1], v_dash[i, 2], dwx, dwy, dwz, mi, k_n, params[4],
                          k_t, params[6], mu, sx, sy, sz, dt_shear)
            fx += res[0]
            fy += res[1]
            fz += res[2]
            if ROTATION:
                tx += -ci * res[3]
                ty += -ci * res[4]
                tz += -ci * res[5]
            if HISTORY:
                wall_shear_out[i, wall, 0] = res[6]
                wall_shear_out[i, wall, 1] = res[7]
                wall_shear_out[i, wall, 2] = res[8]
            if TRACK_SLIP and wall_slip_out.shape[0] > 0:
                wall_slip_out[i, wall, 0] = res[9]
                wall_slip_out[i, wall, 1] = res[10]
                wall_slip_out[i, wall, 2] = res[11]
            energy[i, 0] += res[12]
            energy[i, 1] += res[13]
            energy[i, 2] += res[14]
    force[i, 0], force[i, 1], force[i, 2] = fx, fy, fz
    if ROTATION:
        torque[i, 0], torque[i, 1], torque[i, 2] = tx, ty, tz


@njit(cache=True, inline="always")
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


@njit(cache=True)
def rebuild(x, radius, fixed, box_lo, box_len, skin, nbr, x_built):
    nbr = build_neighbours(x, radius, fixed, box_lo, box_len, skin, HISTORY, nbr[0], nbr[1], nbr[2])
    x_built[:] = x
    return nbr

@njit(cache=True, parallel=PARALLEL)
def half_kick(v, w, force, torque, inv_mass, inv_inertia, fixed, h):
    for i in prange(v.shape[0]):
        if fixed[i]:
            continue
        for a in range(3):
            v[i, a] += h * force[i, a] * inv_mass[i]
            if ROTATION:
                w[i, a] += h * torque[i, a] * inv_inertia[i]


@njit(cache=True)
def predicted(out, base, rate, inv, fixed, h):
    for i in range(base.shape[0]):
        for a in range(3):
            out[i, a] = base[i, a] if fixed[i] else base[i, a] + h * rate[i, a] * inv[i]


@njit(cache=True)
def drift(x, v, fixed, dt):
    for i in range(x.shape[0]):
        if not fixed[i]:
            x[i, 0] += dt * v[i, 0]
            x[i, 1] += dt * v[i, 1]
            x[i, 2] += dt * v[i, 2]


CHUNKS = 64  # blocks of the fused pass; each keeps its own largest displacement (a max: order-free)


@njit(cache=True, parallel=PARALLEL)
def kick_drift(dt, x, v, w, image, force, torque, inv_mass, inv_inertia, fixed, x_built, box_lo, box_len,
               v_eval, w_eval):
    """The first half of a Verlet step in one pass over the particles (one thread per block of particles):
    half kick, drift, periodic wrap, the predicted full-step velocity of the "paper" dashpots, and the largest
    squared displacement since the last rebuild. Per particle the same operations as the separate passes, in the
    same order, so the results are bitwise those of the serial loops."""
    n = x.shape[0]
    h = 0.5 * dt
    worst = np.zeros(CHUNKS)
    for c in prange(CHUNKS):
        for i in range(c * n // CHUNKS, (c + 1) * n // CHUNKS):
            if fixed[i]:
                if PREDICT:
                    for a in range(3):
                        v_eval[i, a] = v[i, a]
                        if ROTATION:
                            w_eval[i, a] = w[i, a]
                continue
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
            worst[c] = max(worst[c], dx * dx + dy * dy + dz * dz)
    return worst.max()


@njit(cache=True, parallel=PARALLEL)
def wall_candidates(x, radius, fixed, planes, segments, skin):
    """Per particle, the walls closer than R + skin (in wall order): the only walls it can touch before the
    next rebuild, which comes before any particle has moved 0.45 skin. A wall left out has a zero spring (the
    contact ended while the particle was still within R + skin, and the kernel zeroed it then)."""
    n = x.shape[0]
    n_planes = planes.shape[0]
    n_walls = n_planes + segments.shape[0]
    count = np.zeros(n, np.int64)
    index = np.zeros((n, max(1, n_walls)), np.int64)
    for i in prange(n):
        if fixed[i]:
            continue
        for wall in range(n_walls):
            if wall < n_planes:
                overlap, _, _, _ = plane_contact(x[i, 0], x[i, 1], x[i, 2], radius[i], planes[wall])
            else:
                overlap, _, _, _ = segment_contact(x[i, 0], x[i, 1], x[i, 2], radius[i], segments[wall - n_planes])
            if overlap > -skin:
                index[i, count[i]] = wall
                count[i] += 1
    return count, index


@njit(cache=True)
def listed_for(nbr, x_built, radius, fixed, planes, segments, skin):
    """What goes with a neighbour list: each particle's candidate walls and the per-entry pair buffer."""
    wall_count, wall_index = wall_candidates(x_built, radius, fixed, planes, segments, skin)
    return wall_count, wall_index, pair_buffer(nbr[1].shape[0])


@njit(cache=True)
def advance(n_steps, dt, x, v, w, image, force, torque, radius, mass, inv_mass, inv_inertia, fixed,
            nbr, x_built, wall_shear, planes, segments, box_lo, box_len, gravity, drag_box, drag_coefficient,
            params, skin, scratch, budget):
    """Advance n_steps; returns the (possibly rebuilt) neighbour list and the number of rebuilds.

    The wall candidates are recomputed from x_built (the positions of the last rebuild, part of the State), so a
    resumed run sees the very lists an uninterrupted one did. `budget` (DISSIPATED, RATE, ELASTIC) is carried
    in the State too: Verlet's trapezoid needs the dissipation rate of the step before.
    """
    rebuilds = 0
    trigger = (0.45 * skin) ** 2
    v_eval, w_eval = scratch[0], scratch[1]
    no_slip = np.zeros((0, 3))
    no_wall_slip = np.zeros((0, 0, 3))
    wall_count, wall_index, pair = listed_for(nbr, x_built, radius, fixed, planes, segments, skin)
    energy = np.zeros((x.shape[0], 3))
    for _ in range(n_steps):
        if not RK2:
            worst = kick_drift(dt, x, v, w, image, force, torque, inv_mass, inv_inertia, fixed, x_built, box_lo,
                               box_len, v_eval, w_eval)
            if worst > trigger:
                nbr = rebuild(x, radius, fixed, box_lo, box_len, skin, nbr, x_built)
                wall_count, wall_index, pair = listed_for(nbr, x_built, radius, fixed, planes, segments, skin)
                rebuilds += 1
            if PREDICT:
                vv, ww = v_eval, w_eval if ROTATION else w
            else:
                vv, ww = v, w
            compute_forces_listed(x, v, w, vv, ww, radius, mass, fixed, nbr[0], nbr[1], nbr[3], nbr[4], pair,
                                  nbr[2], nbr[2], no_slip,
                                  planes, segments, wall_shear, wall_shear, no_wall_slip, box_len, gravity,
                                  drag_box, drag_coefficient, params, dt, force, torque, wall_count, wall_index,
                                  energy)
            elastic, power, loss = energy_sums(energy)
            # the trapezoid rule over the step, as Verlet's two half kicks weigh the forces at its two ends; the
            # slider's work over the step counts as a rate too (loss / dt), else the frames lag by half its step
            rate = power + loss / dt
            budget[DISSIPATED] += 0.5 * dt * (budget[RATE] + rate)
            budget[RATE] = rate
            budget[ELASTIC] = elastic
            half_kick(v, w, force, torque, inv_mass, inv_inertia, fixed, 0.5 * dt)
        else:
            if max_displacement_squared(x, x_built, fixed, box_len) > trigger:
                nbr = rebuild(x, radius, fixed, box_lo, box_len, skin, nbr, x_built)
                wall_count, wall_index, pair = listed_for(nbr, x_built, radius, fixed, planes, segments, skin)
                rebuilds += 1
            heun_step(dt, x, v, w, image, force, torque, radius, mass, inv_mass, inv_inertia, fixed, nbr, pair,
                      wall_shear, planes, segments, box_lo, box_len, gravity, drag_box, drag_coefficient,
                      params, scratch, wall_count, wall_index, energy, budget)
    return nbr, rebuilds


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
def heun_step(dt, x, v, w, image, force, torque, radius, mass, inv_mass, inv_inertia, fixed, nbr, pair,
              wall_shear, planes, segments, box_lo, box_len, gravity, drag_box, drag_coefficient, params,
              scratch, wall_count, wall_index, energy, budget):
    """y_{n+1} = y_n + dt/2 (f(y_n) + f(y_n + dt f(y_n))); springs integrate v_t the same way, and so does the
    dissipated energy (the power of the two stages; the cap's losses at both as they happen)."""
    x0, v0, w0 = x.copy(), v.copy(), w.copy()
    shear = nbr[2]
    stage_shear, slip1, slip2 = np.empty_like(shear), np.empty_like(shear), np.empty_like(shear)
    # zeros, not empty: the kernel writes only the candidate walls' entries (the others are zero springs)
    wall_stage, wall_slip1, wall_slip2 = (np.zeros_like(wall_shear), np.zeros_like(wall_shear),
                                          np.zeros_like(wall_shear))
    # stage 1 at y_n: the stored springs, projected and capped, without increment
    compute_forces_listed(x0, v0, w0, v0, w0, radius, mass, fixed, nbr[0], nbr[1], nbr[3], nbr[4], pair, shear,
                          stage_shear, slip1,
                          planes, segments, wall_shear, wall_stage, wall_slip1, box_len, gravity, drag_box,
                          drag_coefficient, params, 0.0, force, torque, wall_count, wall_index, energy)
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
    compute_forces_listed(x, v, w, v, w, radius, mass, fixed, nbr[0], nbr[1], nbr[3], nbr[4], pair, stage_shear,
                          stage_shear, slip2,
                          planes, segments, wall_stage, wall_stage, wall_slip2, box_len, gravity, drag_box,
                          drag_coefficient, params, 0.0, force, torque, wall_count, wall_index, energy)
    elastic2, power2, loss2 = energy_sums(energy)
    if HISTORY:
        # stage 2 saw the increment dt * slip1 already in its springs: the slider's work over it is
        # `laws.spring_loss` with that increment, which differs from what the kernel counted by this much
        loss2 -= 0.5 * params[1] * dt * (increment_work(trial, stage_shear, slip1)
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
        wrap_periodic(x, image, fixed, box_lo, box_len)

