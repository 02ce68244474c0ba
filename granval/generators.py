"""Generated packings and geometry, declared in a scene file and expanded when it is loaded (Sections 2.4, 3.1, 4.1).

- `[sample]`: free particles with Gaussian diameters truncated at +-cutoff sigma, placed without overlap on a
  jittered lattice (filled from the bottom) or at random in a region.
- `[[rough_wall]]`: a hexagonal close-packed layer of fixed particles touching a wall plane (the rough walls).
- `[hopper]`: two plane segments at angle alpha that close a channel of half-width W to a slit.
All randomness comes from the scene's seed, so a scene file always expands to the same particles.
"""
from __future__ import annotations

import math

import numpy as np


class GeneratorError(ValueError):
    """Raised with the key and the allowed range when a generator cannot do what the scene asks."""


def truncated_gaussian_diameters(count: int, mean: float, std: float, cutoff: float, rng) -> np.ndarray:
    """Diameters ~ N(mean, std) restricted to mean +- cutoff std by resampling (Section 3.1)."""
    out = rng.normal(mean, std, count)
    while True:
        bad = np.abs(out - mean) > cutoff * std
        if not bad.any():
            return out
        out[bad] = rng.normal(mean, std, int(bad.sum()))


def lattice_positions(count: int, lo, hi, spacing: float, jitter: float, rng, where="[sample]",
                      admissible=None) -> np.ndarray:
    """The `count` lowest sites (in y) of a cubic lattice of `spacing` inside [lo, hi], each jittered a little.

    Layers fill from the bottom, each row by row along x then z; site k is found by arithmetic, so a region
    far larger than the sample costs nothing. `admissible` (sites (n, 3) -> bool (n,)), where given, leaves out
    the sites it refuses (those behind a hopper's plates: `above_plates`); where it refuses none of the `count`
    lowest sites the result is the same as without it."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    n = np.floor((hi - lo) / spacing + 1e-9)
    if np.any(n < 1) or float(np.prod(n)) < count:
        raise GeneratorError(f"{where}: count = {count} does not fit the region {lo.tolist()} .. {hi.tolist()} "
                             f"(at most {float(np.prod(np.maximum(n, 0))):.0f} particles at spacing {spacing:g} m); "
                             "enlarge the region or lower the count")
    nx, nz = (int(min(n[a], count)) for a in (0, 2))   # more sites per row or layer than particles: never reached
    k = np.arange(count)
    sites = np.stack([(k % (nx * nz)) // nz, k // (nx * nz), k % nz], axis=1)
    start = lo + 0.5 * (hi - lo - (n - 1) * spacing)
    chosen = start + sites * spacing
    if admissible is not None and not admissible(chosen).all():
        chosen = _admissible_sites(count, start, n, spacing, admissible, where)
    return chosen + rng.uniform(-jitter, jitter, (count, 3))


def _admissible_sites(count: int, start, n, spacing: float, admissible, where: str) -> np.ndarray:
    """The `count` lowest admissible sites of the lattice (`lattice_positions`), layer by layer from the bottom."""
    nx, ny, nz = (int(v) for v in n)
    m = np.arange(nx * nz)
    layer = np.stack([m // nz, np.zeros_like(m), m % nz], axis=1)
    taken, found = [], 0
    for j in range(ny):
        sites = start + (layer + [0, j, 0]) * spacing
        sites = sites[admissible(sites)]
        taken.append(sites[:count - found])
        found += len(taken[-1])
        if found == count:
            return np.concatenate(taken)
    raise GeneratorError(f"{where}: count = {count} does not fit the region above the hopper's plates (at most "
                         f"{found} lattice sites at spacing {spacing:g} m lie inside the hopper); enlarge the region "
                         "or lower the count")


def above_plates(half_width: float, slit: float, angle_deg: float, y: float, clearance: float):
    """The sites (n, 3) -> bool (n,) inside a hopper (`hopper_segments`): on the inner side of both plates'
    lines and at least `clearance` (m) from each plate, so that no bead placed there starts behind or in a plate."""
    a = math.radians(angle_deg)
    c, s = math.cos(a), math.sin(a)
    length = (half_width - 0.5 * slit) / c

    def admissible(sites: np.ndarray) -> np.ndarray:
        rx, ry = np.abs(sites[:, 0]) - 0.5 * slit, sites[:, 1] - y   # from the slit's edge on the site's side
        along = np.clip(rx * c + ry * s, 0.0, length)
        distance = np.hypot(rx - along * c, ry - along * s)
        return (ry * c - rx * s > 0.0) & (distance >= clearance)
    return admissible


def random_positions(radius: np.ndarray, lo, hi, rng, max_tries: int = 200, where="[sample]") -> np.ndarray:
    """Random sequential addition without overlap (largest first), with a cell hash to test candidates."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    order = np.argsort(-radius)
    cell = 2.0 * radius.max()
    grid: dict[tuple, list[int]] = {}
    pos = np.zeros((len(radius), 3))
    for k, i in enumerate(order):
        r = radius[i]
        for _ in range(max_tries):
            p = rng.uniform(lo + r, hi - r)
            key = tuple((p // cell).astype(int))
            clash = False
            for dx in (-1, 0, 1):
                for dy in (-1, 0, 1):
                    for dz in (-1, 0, 1):
                        for j in grid.get((key[0] + dx, key[1] + dy, key[2] + dz), ()):
                            if np.sum((pos[j] - p) ** 2) < (r + radius[j]) ** 2:
                                clash = True
                                break
                        if clash:
                            break
                    if clash:
                        break
                if clash:
                    break
            if not clash:
                pos[i] = p
                grid.setdefault(key, []).append(i)
                break
        else:
            raise GeneratorError(f"{where}: could not place particle {k + 1} of {len(radius)} at random without "
                                 f"overlap after {max_tries} tries; use placement = \"lattice\", enlarge the "
                                 "region or lower the count")
    return pos


def hcp_layer_count(u_range, v_range, diameter: float) -> float:
    """An upper bound of the beads `hcp_layer` places (a float: the ranges may be absurdly large)."""
    with np.errstate(over="ignore"):
        rows = (v_range[1] - v_range[0]) / (math.sqrt(3.0) / 2.0 * diameter) + 1.0
        return float(rows * ((u_range[1] - u_range[0]) / diameter + 2.0))


def hcp_layer(point, normal, u, v, u_range, v_range, diameter: float) -> np.ndarray:
    """Centres of a hexagonal close-packed layer of spheres touching the plane (point, normal) (rough walls).

    Rows run along u with spacing D, alternate rows are shifted by D/2, rows are sqrt(3) D / 2 apart along v.
    """
    point, normal = np.asarray(point, float), np.asarray(normal, float) / np.linalg.norm(normal)
    u, v = np.asarray(u, float) / np.linalg.norm(u), np.asarray(v, float) / np.linalg.norm(v)
    row_gap = math.sqrt(3.0) / 2.0 * diameter
    centres = []
    for row in range(int(math.floor((v_range[1] - v_range[0]) / row_gap + 1e-9)) + 1):
        b = v_range[0] + row * row_gap
        shift = 0.5 * diameter * (row % 2)
        a = u_range[0] + shift
        while a <= u_range[1] + 1e-12:
            centres.append(point + a * u + b * v + 0.5 * diameter * normal)
            a += diameter
    return np.array(centres).reshape(-1, 3)


def hopper_top(y: float, half_width: float, slit: float, angle_deg: float) -> float:
    """Height of the plates' upper edge: they rise from the slit edge to the wall at alpha from the horizontal."""
    return y + (half_width - 0.5 * slit) * math.tan(math.radians(angle_deg))


def hopper_segments(half_width: float, slit: float, angle_deg: float, y: float, z_lo: float, z_hi: float):
    """The two hopper plates as (corner, edge1, edge2): from the slit edges at height y up to the side walls x = +-W."""
    run = half_width - 0.5 * slit
    rise = run * math.tan(math.radians(angle_deg))
    depth = np.array([0.0, 0.0, z_hi - z_lo])
    left = (np.array([-0.5 * slit, y, z_lo]), np.array([-run, rise, 0.0]), depth)
    right = (np.array([0.5 * slit, y, z_lo]), np.array([run, rise, 0.0]), depth)
    return [left, right]
