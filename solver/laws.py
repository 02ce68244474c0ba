"""Contact force laws, one small function per sub-model, shared by particle pairs and walls (Section 2.2).

Conventions (physically consistent; the paper's Eqs. 5, 8 and 16 mix the signs of "j relative to i"):
  n      unit normal pointing from the partner j (particle or wall point) to particle i
  vr     v_i - v_j, translational relative velocity
  w      c_i omega_i + c_j omega_j, lever-weighted spin sum (c = R for "paper" and "lammps", R - overlap/2 for
         "liggghts")
  v_t    vr - (vr.n) n - w x n: the sliding velocity of i's surface over j's at the contact (Eqs. 8, 13)
The result is the force on i and n x F_t; the torques are -c_i n x F_t on i and -c_j n x F_t on j (Eq. 4), and
the partner gets the opposite force.

`tangential` and `variant` are compile-time constants in the kernels that call these. The functions are compiled
once per machine with both branches, and LLVM inlines them into the kernels (`inlining.inlined`), where the
constants fold the other branches away: a scene pays only for its own model.
"""
from __future__ import annotations

import math

from .inlining import inlined

NONE, STATIC, HISTORY, CAPPED = 0, 1, 2, 3
PAPER, LIGGGHTS, LAMMPS = 0, 1, 2
ROUNDOFF = 1e-12  # relative: sliding speeds below this fraction of the relative velocity are round-off


@inlined
def normal_force(variant, overlap, vn, m_eff, k_n, damping_n):
    """Eq. 5 (scalar along n): (k_n d - eta_n v_n, eta_n), eta_n from Eq. 10 ("paper") or m* gamman ("liggghts",
    "lammps").

    Not clipped: a contact may go tensile just before it ends, as in Eq. 5 and in LIGGGHTS (limitForce off),
    so the rebound restitution is exactly e in continuous time.
    """
    if variant == PAPER:
        # abs() changes no bit of a positive product, but tells the compiler the root is real: the sqrt needs no
        # libm call (errno), and the kernels' contact loop vectorises
        eta_n = damping_n * math.sqrt(abs(m_eff * k_n))
    else:
        eta_n = m_eff * damping_n
    return k_n * overlap - eta_n * vn, eta_n


@inlined
def static_friction(variant, fn_abs, vtx, vty, vtz, m_eff, mu, gammat, roundoff):
    """Eq. 16: F_t = -mu |F_n| t, t = v_t/|v_t|.  LIGGGHTS no_history and LAMMPS gran/hooke:
    -min(m* gammat |v_t|, mu |F_n|) t.

    Eq. 16 is discontinuous at v_t = 0: a sliding speed at the round-off level of the relative velocity
    (`roundoff`) has no direction, and is taken as no sliding (else a head-on impact whose normal is off by one ulp
    would get the full mu |F_n| along an arbitrary direction, about the normal).
    Written with selects, not branches, so that the kernels' contact loop vectorises; a sliding contact goes
    through the very same operations either way.
    """
    speed = math.sqrt(vtx * vtx + vty * vty + vtz * vtz)
    sliding = speed > roundoff
    divisor = speed if sliding else 1.0
    if variant == PAPER:
        g = mu * fn_abs / divisor
    else:
        g = m_eff * gammat
        cap = mu * fn_abs
        g = cap / divisor if cap < g * speed else g
    if not sliding:
        g = 0.0
    return -g * vtx, -g * vty, -g * vtz


@inlined
def capped_friction(fn_abs, vtx, vty, vtz, m_eff, mu, rate):
    """"staticcap": Eq. 16 with its impulse capped at what stops a fraction f of the slip within a step,
    F_t = -min(mu |F_n|, f m_t |v_t| / dt) t, m_t the contact's tangential effective mass (1/m_t = 1/m_i + 1/m_j +
    R_i^2/I_i + R_j^2/I_j: 2/7 m* for solid spheres, walls included). It is the LIGGGHTS/LAMMPS form of
    `static_friction` with m* gammat = f m_t / dt (`rate` = f / (3.5 dt): `physics.capped_friction_rate`).
    Not the paper's discrete model.

    Sliding faster than mu |F_n| dt / (f m_t) it is Eq. 16 itself, bit for bit; slower, a dashpot that takes the
    fraction f of the slip away per step, so a contact that should stick comes to rest instead of flipping its
    force every step, and the law is continuous at v_t = 0 (no round-off guard). As dt -> 0 both laws tend to the
    same Coulomb law, sticking where mu |F_n| suffices. One contact alone is stable under Verlet with the paper's
    predicted velocity for f < 1 (f = 1 leaves an alternating mode, z = -1), but a bead's sticking contacts add
    their rates, each cap assuming the others fixed: f = 1/2 still chatters in a settled bed, f = 1/4 does not
    (`physics.CAPPED_FRACTION`, measured in docs/verification-benchmarks.md).
    """
    return static_friction(LIGGGHTS, fn_abs, vtx, vty, vtz, m_eff, mu, rate, 0.0)


@inlined
def history_friction(variant, fn_abs, nx, ny, nz, vtx, vty, vtz, dvx, dvy, dvz, sx, sy, sz, dt_shear, m_eff, k_t,
                     mu, damping_t):
    """Eqs. 12-15: linear tangential spring with dashpot and Coulomb cap; returns (F_t, updated spring s).

    "paper": the stored displacement is rotated into the current tangent plane keeping its length (the 3-D frame
    rotation of Section 2.2), then s += v_t dt; the trial force -k_t s - eta_t v_t is capped at mu |F_n| and s is
    reset to match the capped force.
    "liggghts" (tangential history): s += v_t dt, then projected (length not kept); only the spring is compared with
    mu |F_n|; when sliding F_t = spring rescaled and s = -F_t / k_t, else F_t = spring - m* gammat v_t.
    "lammps" (gran/hooke/history, linear_history_classic): s += v_t dt, then projected; the trial -k_t s - m* gammat
    v_t is capped at mu |F_n| (spring + dashpot, as the paper) and s reset to -(F_t + m* gammat v_t) / k_t.
    The spring grows with v_t (Verlet's half-step velocity: time-centred, so a sticking contact keeps its energy);
    the dashpot sees d = v_t evaluated where the dashpots are (a predicted full-step velocity for "paper").

    For the energy budget it also returns the dashpot's power eta_t |d|^2 and `loss`, the energy the update
    dissipated (`spring_loss`): the Coulomb slider's and, for "liggghts", the projection's.
    """
    if variant == PAPER:
        eta_t = damping_t
        length = math.sqrt(sx * sx + sy * sy + sz * sz)
        sn = sx * nx + sy * ny + sz * nz
        sx -= sn * nx
        sy -= sn * ny
        sz -= sn * nz
        plane_length = math.sqrt(sx * sx + sy * sy + sz * sz)
        if plane_length > 0.0:
            scale = length / plane_length
            sx *= scale
            sy *= scale
            sz *= scale
        ox, oy, oz = sx, sy, sz
        sx += vtx * dt_shear
        sy += vty * dt_shear
        sz += vtz * dt_shear
        fx = -k_t * sx - eta_t * dvx
        fy = -k_t * sy - eta_t * dvy
        fz = -k_t * sz - eta_t * dvz
        trial = math.sqrt(fx * fx + fy * fy + fz * fz)
        cap = mu * fn_abs
        loss = 0.0
        if trial > cap:
            ratio = cap / trial
            fx *= ratio
            fy *= ratio
            fz *= ratio
            # one division, not three: the kernels' contact loop computes the cap's branch for every contact (it is
            # if-converted), so each division there is paid by all.
            # The "liggghts" law below keeps LIGGGHTS' own divisions, bit for bit
            inv_k_t = 1.0 / k_t
            sx = -(fx + eta_t * dvx) * inv_k_t
            sy = -(fy + eta_t * dvy) * inv_k_t
            sz = -(fz + eta_t * dvz) * inv_k_t
            loss = spring_loss(k_t, ox, oy, oz, sx, sy, sz, vtx * dt_shear, vty * dt_shear, vtz * dt_shear)
        return fx, fy, fz, sx, sy, sz, eta_t * (dvx * dvx + dvy * dvy + dvz * dvz), loss
    if variant == LAMMPS:
        ox, oy, oz = sx, sy, sz
        sx += vtx * dt_shear
        sy += vty * dt_shear
        sz += vtz * dt_shear
        grown = math.sqrt(sx * sx + sy * sy + sz * sz)   # LAMMPS tests the spring before the projection
        sn = sx * nx + sy * ny + sz * nz
        sx -= sn * nx
        sy -= sn * ny
        sz -= sn * nz
        gammat = m_eff * damping_t
        fx = -k_t * sx - gammat * dvx
        fy = -k_t * sy - gammat * dvy
        fz = -k_t * sz - gammat * dvz
        trial = math.sqrt(fx * fx + fy * fy + fz * fz)
        cap = mu * fn_abs
        if trial > cap:
            if grown != 0.0:
                ratio = cap / trial
                fx *= ratio
                fy *= ratio
                fz *= ratio
                sx = -(fx + gammat * dvx) / k_t
                sy = -(fy + gammat * dvy) / k_t
                sz = -(fz + gammat * dvz) / k_t
            else:
                fx = fy = fz = 0.0
        loss = spring_loss(k_t, ox, oy, oz, sx, sy, sz, vtx * dt_shear, vty * dt_shear, vtz * dt_shear)
        return fx, fy, fz, sx, sy, sz, gammat * (dvx * dvx + dvy * dvy + dvz * dvz), loss
    ox, oy, oz = sx, sy, sz
    sx += vtx * dt_shear
    sy += vty * dt_shear
    sz += vtz * dt_shear
    sn = sx * nx + sy * ny + sz * nz
    sx -= sn * nx
    sy -= sn * ny
    sz -= sn * nz
    shear_length = math.sqrt(sx * sx + sy * sy + sz * sz)
    fx = -k_t * sx
    fy = -k_t * sy
    fz = -k_t * sz
    cap = mu * fn_abs
    power = 0.0
    if k_t * shear_length > cap:
        if shear_length != 0.0:
            ratio = cap / (k_t * shear_length)
            fx *= ratio
            fy *= ratio
            fz *= ratio
            sx = -fx / k_t
            sy = -fy / k_t
            sz = -fz / k_t
        else:
            fx = fy = fz = 0.0
    else:
        gammat = m_eff * damping_t
        fx -= gammat * dvx
        fy -= gammat * dvy
        fz -= gammat * dvz
        power = gammat * (dvx * dvx + dvy * dvy + dvz * dvz)
    # the projection (even without the cap) takes the spring's normal part: a loss of this law, counted
    loss = spring_loss(k_t, ox, oy, oz, sx, sy, sz, vtx * dt_shear, vty * dt_shear, vtz * dt_shear)
    return fx, fy, fz, sx, sy, sz, power, loss


@inlined
def spring_loss(k_t, ox, oy, oz, sx, sy, sz, ix, iy, iz):
    """Energy a spring update o -> s with increment i = v_t dt dissipated: what it held, 1/2 k_t |o|^2, plus the
    work put in, 1/2 k_t (o + s).i (its force averaged over the update), less what it holds, 1/2 k_t |s|^2.
    Zero when it sticks (s = o + i); k_t c |i| when it slides at the cap c; all it held when the cap collapses.
    (1/2 k_t (|o + i|^2 - |s|^2) would count the trial's excess over the cap too: O(dt) too much when sliding.)"""
    return 0.5 * k_t * (ox * ox + oy * oy + oz * oz - (sx * sx + sy * sy + sz * sz)
                        + (ox + sx) * ix + (oy + sy) * iy + (oz + sz) * iz)


@inlined
def released_spring(k_t, sx, sy, sz, nx, ny, nz, vrx, vry, vrz, wx, wy, wz, dt_shear):
    """What a spring s still held when its contact ended, with the work of its last increment (`spring_loss` with
    s_new = 0): 1/2 k_t (|s|^2 + s.v_t dt)."""
    _, vtx, vty, vtz = sliding_velocity(nx, ny, nz, vrx, vry, vrz, wx, wy, wz)
    return 0.5 * k_t * (sx * sx + sy * sy + sz * sz + (sx * vtx + sy * vty + sz * vtz) * dt_shear)


@inlined
def sliding_velocity(nx, ny, nz, vrx, vry, vrz, wx, wy, wz):
    """(v_n, v_t): normal and tangential relative velocity at the contact, v_t = vr - v_n n - w x n (Eqs. 8, 9, 13)."""
    vn = vrx * nx + vry * ny + vrz * nz
    return (vn, vrx - vn * nx - (wy * nz - wz * ny), vry - vn * ny - (wz * nx - wx * nz),
            vrz - vn * nz - (wx * ny - wy * nx))


@inlined
def contact(tangential, variant, nx, ny, nz, overlap, vrx, vry, vrz, wx, wy, wz, drx, dry, drz, dwx, dwy, dwz,
            m_eff, k_n, damping_n, k_t, damping_t, mu, sx, sy, sz, dt_shear):
    """One contact: returns force on i (3), n x F_t (3; times -c the torque on either side), spring s (3), the
    springs' sliding velocity (3), and for the energy budget the elastic energy after the update
    (1/2 k_n d^2 + 1/2 k_t |s|^2), the dissipated power (dashpots, static friction) and the spring energy the
    update removed (Coulomb slip; `history_friction`).

    (vr, w) are the velocities the springs integrate; (dr, dw) those the dashpots and the static friction see.
    Both are the same state for RK2 and for the "liggghts" laws (which damp with Verlet's half step).
    """
    _, vtx, vty, vtz = sliding_velocity(nx, ny, nz, vrx, vry, vrz, wx, wy, wz)
    dvn, dvx, dvy, dvz = sliding_velocity(nx, ny, nz, drx, dry, drz, dwx, dwy, dwz)
    fn, eta_n = normal_force(variant, overlap, dvn, m_eff, k_n, damping_n)
    elastic = 0.5 * k_n * overlap * overlap
    power = eta_n * dvn * dvn
    loss = 0.0
    ftx = fty = ftz = 0.0
    if tangential == STATIC:
        roundoff = 0.0
        if variant == PAPER:  # the LIGGGHTS law is continuous at v_t = 0: nothing to guard
            roundoff = ROUNDOFF * (abs(drx) + abs(dry) + abs(drz) + abs(dwx) + abs(dwy) + abs(dwz))
        ftx, fty, ftz = static_friction(variant, abs(fn), dvx, dvy, dvz, m_eff, mu, damping_t, roundoff)
        power -= ftx * dvx + fty * dvy + ftz * dvz
    elif tangential == CAPPED:  # damping_t: the cap's rate (`solver/parameters.py`)
        ftx, fty, ftz = capped_friction(abs(fn), dvx, dvy, dvz, m_eff, mu, damping_t)
        power -= ftx * dvx + fty * dvy + ftz * dvz
    elif tangential == HISTORY:
        ftx, fty, ftz, sx, sy, sz, power_t, loss = history_friction(
            variant, abs(fn), nx, ny, nz, vtx, vty, vtz, dvx, dvy, dvz, sx, sy, sz, dt_shear, m_eff, k_t, mu,
            damping_t)
        elastic += 0.5 * k_t * (sx * sx + sy * sy + sz * sz)
        power += power_t
    # n x F_t: the torque on i is -c_i n x F_t (Eq. 4 with n pointing from j to i), on j -c_j n x F_t
    cx = ny * ftz - nz * fty
    cy = nz * ftx - nx * ftz
    cz = nx * fty - ny * ftx
    return (fn * nx + ftx, fn * ny + fty, fn * nz + ftz, cx, cy, cz, sx, sy, sz, vtx, vty, vtz, elastic, power,
            loss)
