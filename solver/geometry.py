"""Walls as infinite-mass points (Section 2.2): the closest wall point to a particle centre plays partner j, R_j = 0.

Planes are rows [point(3), unit normal(3)]; segments (parallelograms) are rows
[corner(3), edge1(3), edge2(3), unit normal(3), inverse Gram matrix (g11, g12, g22)] built by `segment_rows`.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from .inlining import inlined


def plane_rows(planes) -> np.ndarray:
    rows = np.zeros((len(planes), 6))
    for k, p in enumerate(planes):
        rows[k, :3], rows[k, 3:] = p.point, p.normal
    return rows


def segment_rows(segments) -> np.ndarray:
    rows = np.zeros((len(segments), 15))
    for k, s in enumerate(segments):
        normal = np.cross(s.edge1, s.edge2)
        gram = np.array([[s.edge1 @ s.edge1, s.edge1 @ s.edge2], [s.edge1 @ s.edge2, s.edge2 @ s.edge2]])
        inv = np.linalg.inv(gram)
        rows[k] = np.concatenate([s.corner, s.edge1, s.edge2, normal / np.linalg.norm(normal),
                                  [inv[0, 0], inv[0, 1], inv[1, 1]]])
    return rows


@njit(cache=True)
def _closest_on_edge(px, py, pz, ax, ay, az, ex, ey, ez):
    """Closest point to p on the edge a + t e, 0 <= t <= 1."""
    t = ((px - ax) * ex + (py - ay) * ey + (pz - az) * ez) / (ex * ex + ey * ey + ez * ez)
    t = t if t > 0.0 else 0.0  # selects, as min/max give them: those compile as functions of their own
    t = t if t < 1.0 else 1.0
    return ax + t * ex, ay + t * ey, az + t * ez


@njit(cache=True)
def segment_closest_point(px, py, pz, row):
    """Closest point of the parallelogram `row` to p (inside the face, or on one of its four edges)."""
    cx, cy, cz = row[0], row[1], row[2]
    ax, ay, az = row[3], row[4], row[5]
    bx, by, bz = row[6], row[7], row[8]
    dx, dy, dz = px - cx, py - cy, pz - cz
    da = dx * ax + dy * ay + dz * az
    db = dx * bx + dy * by + dz * bz
    s = row[12] * da + row[13] * db
    t = row[13] * da + row[14] * db
    if 0.0 <= s <= 1.0 and 0.0 <= t <= 1.0:
        return cx + s * ax + t * bx, cy + s * ay + t * by, cz + s * az + t * bz
    best = 1e300
    qx = qy = qz = 0.0
    for k in range(4):
        if k == 0:
            ox, oy, oz, ex, ey, ez = cx, cy, cz, ax, ay, az
        elif k == 1:
            ox, oy, oz, ex, ey, ez = cx, cy, cz, bx, by, bz
        elif k == 2:
            ox, oy, oz, ex, ey, ez = cx + ax, cy + ay, cz + az, bx, by, bz
        else:
            ox, oy, oz, ex, ey, ez = cx + bx, cy + by, cz + bz, ax, ay, az
        rx, ry, rz = _closest_on_edge(px, py, pz, ox, oy, oz, ex, ey, ez)
        d2 = (px - rx) ** 2 + (py - ry) ** 2 + (pz - rz) ** 2
        if d2 < best:
            best = d2
            qx, qy, qz = rx, ry, rz
    return qx, qy, qz


@njit(cache=True)
def segment_contact(px, py, pz, radius, row):
    """(overlap, n) of a sphere with a two-sided segment; overlap <= 0 means no contact."""
    qx, qy, qz = segment_closest_point(px, py, pz, row)
    dx, dy, dz = px - qx, py - qy, pz - qz
    dist = math.sqrt(dx * dx + dy * dy + dz * dz)
    if dist > 0.0:
        return radius - dist, dx / dist, dy / dist, dz / dist
    return radius, row[9], row[10], row[11]


@njit(cache=True)
def plane_contact(px, py, pz, radius, row):
    """(overlap, n) of a sphere with a one-sided infinite plane."""
    dist = (px - row[0]) * row[3] + (py - row[1]) * row[4] + (pz - row[2]) * row[5]
    return radius - dist, row[3], row[4], row[5]


@inlined
def near_image(d, length):
    """`minimum_image` for |d| < 1.5 length (length 0: d unchanged), bit for bit, as two selects.

    For the vectorised pair loop: `minimum_image`'s rare fallback (a division and a rounding) is if-converted
    there and paid on every contact. The engine keeps every coordinate along a
    periodic axis within a quarter length of the box (`engine.check_near_box`), so no two differ by 1.5 lengths.
    (A scalar loop takes `minimum_image`, whose branches it predicts.)"""
    half = 0.5 * length
    down = d - length
    up = d + length
    return down if d > half else (up if d < -half else d)


@inlined
def minimum_image(d, length):
    """Shortest periodic separation along one axis (length 0 means not periodic)."""
    # Wrapped coordinates differ by less than one length: a compare and a subtraction, no division (hot loop).
    if length > 0.0:
        half = 0.5 * length
        if d > half:
            d -= length
            if d > half:
                d -= length * np.rint(d / length)
        elif d < -half:
            d += length
            if d < -half:
                d -= length * np.rint(d / length)
    return d


@njit(cache=True)
def wall_candidates(x, radius, fixed, planes, segments, skin):
    """Per particle, the walls closer than R + skin (in wall order): the only walls it can touch before the
    next rebuild, which comes before any particle has moved 0.45 skin. A wall left out has a zero spring (the
    contact ended while the particle was still within R + skin, and the kernel zeroed it then).
    It depends on no switch of the kernels, so it lives here, compiled once per machine, not once per scene's
    kernel set. Serial: it runs once per rebuild, and a threaded loop would compile as a function of its own."""
    n = x.shape[0]
    n_planes = planes.shape[0]
    n_walls = n_planes + segments.shape[0]
    room = n_walls if n_walls > 1 else 1
    # zeroed here, not by np.zeros (np.empty and a fill, each a function compiled for each kind of caller)
    count = np.empty(n, np.int64)
    index = np.empty((n, room), np.int64)
    for i in range(n):
        count[i] = 0
        for q in range(room):
            index[i, q] = 0
        if fixed[i]:
            continue
        for wall in range(n_walls):
            if wall < n_planes:
                overlap, _, _, _ = plane_contact(x[i, 0], x[i, 1], x[i, 2], radius[i], planes[wall])
            else:
                row = segments[wall - n_planes]
                # a segment is no nearer than its plane: a bead well off that plane (most of them) skips the
                # closest-point search; the margin of one more skin keeps the exact test for every bead near the cut
                ahead = (x[i, 0] - row[0]) * row[9] + (x[i, 1] - row[1]) * row[10] + (x[i, 2] - row[2]) * row[11]
                if abs(ahead) > radius[i] + 2.0 * skin:
                    continue
                overlap, _, _, _ = segment_contact(x[i, 0], x[i, 1], x[i, 2], radius[i], row)
            if overlap > -skin:
                index[i, count[i]] = wall
                count[i] += 1
    return count, index
