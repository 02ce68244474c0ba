"""Linked cells (Section 2.3) feeding a Verlet neighbour list with a skin.

The list is a "full" list: every free particle lists every partner (free or fixed) within R_i + R_j + skin, so
a pair of free particles is listed twice, once on each side; fixed particles list nothing. The force kernel
(`kernels.compute_forces`) sums each particle's own row in list order on one thread: no atomics, no buffer
between passes, and the same bits for any thread count. Contact history lives beside the list, one spring per
entry (a free pair's two copies are exact negatives of each other, `kernels.pair_contact`), and is carried over when
the list is rebuilt.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from granval.rows import ROW_ROOM

from .geometry import minimum_image
from .inlining import inlined
from .parallel import prange_only


@njit(cache=True)
def _grid(x, box_lo, box_len, cell):
    """Cell origin, count and size per axis; periodic axes tile the box, others the particles' bounding box."""
    # comparisons, not min/max/int/np.ones: each of those is a NumPy or builtin implementation that compiles as a
    # function of its own, for every argument type and every kind of caller (a cold kernel set compiled 63 of them)
    n = x.shape[0]
    lo = np.empty(3, np.float64)
    count = np.empty(3, np.int64)
    size = np.empty(3, np.float64)
    most = 8.0 * n + 1000.0  # cells in all
    for a in range(3):
        if box_len[a] > 0.0:
            lo[a] = box_lo[a]
            extent = box_len[a]
        else:
            mn, mx = 1e300, -1e300
            for i in range(n):
                mn = x[i, a] if x[i, a] < mn else mn
                mx = x[i, a] if x[i, a] > mx else mx
            lo[a] = mn
            extent = mx - mn
        # capped as a float first (2^52: any larger count is halved below anyway): a bead placed absurdly far would
        # overflow the integer; below the cap the count, the grid and the list are what they always were
        cells = extent / cell
        count[a] = np.int64(cells) if 1.0 <= cells < 2.0 ** 52 else (1 if cells < 1.0 else np.int64(2.0 ** 52))
        size[a] = extent / count[a] if extent / count[a] > cell else cell
    # Particles that flew far apart must not ask for a huge, mostly empty grid (the product in floats: as integers,
    # 6 x 5 x 4e17 cells wrapped to a negative count, and the overlap guard failed on an array of negative size).
    while float(count[0]) * count[1] * count[2] > most:
        for a in range(3):
            extent = count[a] * size[a]
            count[a] = count[a] // 2 if count[a] >= 2 else 1
            size[a] = extent / count[a]
    return lo, count, size


@njit(cache=True)
def _cell_axis(value, lo, count, size, length):
    k = np.int64(math.floor((value - lo) / size))
    if length > 0.0:
        return k % count
    return 0 if k < 0 else (count - 1 if k > count - 1 else k)


@njit(cache=True)
def _cell_of(x, i, lo, count, size, box_len):
    return (_cell_axis(x[i, 0], lo[0], count[0], size[0], box_len[0]),
            _cell_axis(x[i, 1], lo[1], count[1], size[1], box_len[1]),
            _cell_axis(x[i, 2], lo[2], count[2], size[2], box_len[2]))


@njit(cache=True)
def _offsets(count, periodic):
    """Distinct neighbouring-cell offsets per axis (fewer than three cells: no offset twice)."""
    out = np.empty((3, 3), np.int64)
    n = np.empty(3, np.int64)
    for a in range(3):
        if count[a] >= 3 or not periodic[a]:
            out[a, 0], out[a, 1], out[a, 2] = -1, 0, 1
            n[a] = 3
        elif count[a] == 2:
            out[a, 0], out[a, 1], out[a, 2] = 0, 1, 0
            n[a] = 2
        else:
            out[a, 0], out[a, 1], out[a, 2] = 0, 0, 0
            n[a] = 1
    return out, n


@inlined
def _wrap(k, count):
    """A cell index one step outside [0, count) back in (the offsets are -1, 0, 1): no integer division."""
    if k < 0:
        return k + count
    if k >= count:
        return k - count
    return k


@inlined
def _image_shift(k, count, length):
    """What i's coordinate gains for the neighbouring cell k (before wrapping): +L below the box, -L above it."""
    if k < 0:
        return length
    if k >= count:
        return -length
    return 0.0


@inlined
def _neighbour_cell(k, count, periodic, image, length):
    """The neighbouring cell k (before wrapping) along one axis: (its index, what i's coordinate gains for it,
    whether it exists). A periodic axis wraps it (and shifts i by a box length unless `image`: the minimum image
    then decides per candidate); on another axis a cell outside the grid does not exist."""
    if periodic:
        return _wrap(k, count), 0.0 if image else _image_shift(k, count, length), True
    return k, 0.0, 0 <= k < count


@njit(cache=True)
def _scan(i, x, radius, fixed, box_len, skin, lo, count, size, periodic, offsets, n_off, cell_start, order,
          x_sorted, radius_sorted, rows, first, capacity):
    """Count the partners of free particle i within R_i + R_j + skin, storing the first `capacity` of them from
    rows[first].
    Cells are visited in offset order; along the last axis the neighbouring cells are consecutive in memory, so
    unless that axis wraps here they are read as one run of particles (the same order as cell by cell)."""
    if fixed[i]:
        return 0
    ci = _cell_of(x, i, lo, count, size, box_len)
    xi0, xi1, xi2, ri = x[i, 0], x[i, 1], x[i, 2], radius[i]
    # A periodic axis of 3 cells or more: a neighbouring cell across the boundary is one image away, so i is
    # shifted by a box length for that cell (no minimum image per candidate). With fewer cells a cell is its own
    # neighbour on both sides, and the minimum image decides per candidate.
    image0 = periodic[0] and count[0] < 3
    image1 = periodic[1] and count[1] < 3
    image2 = periodic[2] and count[2] < 3
    any_image = image0 or image1 or image2
    c = ci[2]
    run = not periodic[2] or (count[2] >= 3 and 1 <= c <= count[2] - 2)
    c_lo = 0 if c - 1 < 0 else c - 1  # selects, not min/max: see _grid
    c_hi = count[2] - 1 if count[2] - 1 < c + 1 else c + 1
    found = 0
    for oa in range(n_off[0]):
        a, shift0, inside = _neighbour_cell(ci[0] + offsets[0, oa], count[0], periodic[0], image0, box_len[0])
        if not inside:
            continue
        x0 = xi0 + shift0
        for ob in range(n_off[1]):
            b, shift1, inside = _neighbour_cell(ci[1] + offsets[1, ob], count[1], periodic[1], image1, box_len[1])
            if not inside:
                continue
            x1 = xi1 + shift1
            base = (a * count[1] + b) * count[2]
            for oc in range(1 if run else n_off[2]):
                x2 = xi2
                if run:
                    p0, p1 = cell_start[base + c_lo], cell_start[base + c_hi + 1]
                else:  # periodic along this axis (else the cells are one run)
                    # periodic[2] is True here; a literal True would compile _neighbour_cell a second time
                    cc, shift2, _ = _neighbour_cell(c + offsets[2, oc], count[2], periodic[2], image2, box_len[2])
                    x2 = xi2 + shift2
                    p0, p1 = cell_start[base + cc], cell_start[base + cc + 1]
                if not any_image:  # the usual case: no per-candidate image tests
                    for p in range(p0, p1):
                        j = order[p]
                        dx = x0 - x_sorted[p, 0]
                        dy = x1 - x_sorted[p, 1]
                        dz = x2 - x_sorted[p, 2]
                        cut = ri + radius_sorted[p] + skin
                        rows[first + (capacity - 1 if capacity - 1 < found else found)] = j
                        found += 1 if (dx * dx + dy * dy + dz * dz < cut * cut) & (j != i) else 0
                    continue
                for p in range(p0, p1):
                    j = order[p]
                    dx = x0 - x_sorted[p, 0]
                    dy = x1 - x_sorted[p, 1]
                    dz = x2 - x_sorted[p, 2]
                    if image0:
                        dx = minimum_image(dx, box_len[0])
                    if image1:
                        dy = minimum_image(dy, box_len[1])
                    if image2:
                        dz = minimum_image(dz, box_len[2])
                    cut = ri + radius_sorted[p] + skin
                    # every candidate is written, and the count moves on by the test: no branch to mispredict
                    # (a write past the room stays in its last slot; the caller then scans again with more room)
                    rows[first + (capacity - 1 if capacity - 1 < found else found)] = j
                    found += 1 if (dx * dx + dy * dy + dz * dz < cut * cut) & (j != i) else 0
    return found


@njit(cache=True, parallel=prange_only())
def build_neighbours(x, radius, fixed, box_lo, box_len, skin, history, old_start, old_index, old_shear):
    """Rebuild the full neighbour list; returns (start, index, shear), the springs carried over by partner."""
    n = x.shape[0]
    largest = 0.0  # loops, not radius.max() and the like: see _grid
    for i in range(n):
        largest = radius[i] if radius[i] > largest else largest
    cell = 2.0 * largest + skin
    lo, count, size = _grid(x, box_lo, box_len, cell)
    periodic = np.empty(3, np.bool_)  # a loop, not `box_len > 0.0`: an array expression compiles as a function
    for a in range(3):
        periodic[a] = box_len[a] > 0.0
    ncell = count[0] * count[1] * count[2]
    cell_id = np.empty(n, np.int64)
    for i in range(n):
        c = _cell_of(x, i, lo, count, size, box_len)
        cell_id[i] = (c[0] * count[1] + c[1]) * count[2] + c[2]
    cell_start = np.empty(ncell + 1, np.int64)
    for c in range(ncell + 1):
        cell_start[c] = 0
    for i in range(n):
        cell_start[cell_id[i] + 1] += 1
    fill = np.empty(ncell, np.int64)
    for c in range(ncell):
        cell_start[c + 1] += cell_start[c]
        fill[c] = cell_start[c]
    order = np.empty(n, np.int64)
    for i in range(n):
        order[fill[cell_id[i]]] = i
        fill[cell_id[i]] += 1
    offsets, n_off = _offsets(count, periodic)
    # the particles' positions and radii in cell order: a cell's run is read from consecutive memory
    x_sorted = np.empty((n, 3), np.float64)
    radius_sorted = np.empty(n, np.float64)
    for p in range(n):
        j = order[p]
        x_sorted[p, 0], x_sorted[p, 1], x_sorted[p, 2] = x[j, 0], x[j, 1], x[j, 2]
        radius_sorted[p] = radius[j]

    # One scan per particle into a row of fixed capacity (the longest old row and some room), then the rows packed
    # into the list: half the distance tests of counting first and scanning again to write. A row that did not
    # fit makes the scan run again with room for the longest row found (rare: the packing got denser).
    capacity = np.int64(ROW_ROOM)  # int64, not Literal[int](16): one signature of _scan
    for i in range(old_start.shape[0] - 1):
        room = old_start[i + 1] - old_start[i] + ROW_ROOM
        capacity = room if room > capacity else capacity
    found = np.empty(n, np.int64)
    rows = np.empty(0, np.int64)
    while True:
        rows = np.empty(n * capacity, np.int64)
        for i in prange(n):
            # i as int64: the parallel loop's own index is uint64, and _scan would compile a second time for it
            found[i] = _scan(np.int64(i), x, radius, fixed, box_len, skin, lo, count, size, periodic, offsets, n_off,
                             cell_start, order, x_sorted, radius_sorted, rows, i * capacity, capacity)
        longest = 0
        for i in range(n):
            longest = found[i] if found[i] > longest else longest
        if longest < capacity:  # a full row may have had its last entry overwritten: scan it again
            break
        capacity = longest + 1
    counts = np.empty(n + 1, np.int64)
    counts[0] = 0
    for i in range(n):
        counts[i + 1] = counts[i] + found[i]
    index = np.empty(counts[n], np.int64)
    carry = history and old_shear.shape[0] > 0
    shear = np.empty((counts[n] if history else 0, 3), np.float64)
    # each row packed, then its springs carried over from the old list, in one threaded loop (one loop fewer to
    # compile: each threaded loop is a function of its own)
    for i in prange(n):
        for q in range(found[i]):
            index[counts[i] + q] = rows[i * capacity + q]
        if history:
            for k in range(counts[i], counts[i + 1]):
                shear[k, 0] = shear[k, 1] = shear[k, 2] = 0.0
        if carry:
            m0, m1 = old_start[i], old_start[i + 1]
            # the old row is searched from just past the last partner found: both rows are in cell-scan order,
            # and between two rebuilds few partners change places, so the search mostly ends at its first step
            m = m0
            for k in range(counts[i], counts[i + 1]):
                j = index[k]
                for _ in range(m1 - m0):
                    if m >= m1:
                        m = m0
                    if old_index[m] == j:
                        shear[k, 0] = old_shear[m, 0]
                        shear[k, 1] = old_shear[m, 1]
                        shear[k, 2] = old_shear[m, 2]
                        m += 1
                        break
                    m += 1
    return counts, index, shear


@njit(cache=True, parallel=prange_only())
def twin_entries(start, index, fixed, bounds):
    """Per list entry (i lists j), the entry of the same pair in j's row (j lists i) where i and j are free
    particles of one block (block b holds the particles bounds[b]..bounds[b+1]-1), else -1. Each pair is searched
    once, from the earlier row, which writes both entries (no other row writes them). Rows of one block are close
    in memory, so the search of j's row is short and cached."""
    n = start.shape[0] - 1
    twin = np.empty(index.shape[0], np.int64)
    for k in range(index.shape[0]):  # serial: a threaded loop more would compile as a function of its own
        twin[k] = -1
    for b in prange(bounds.shape[0] - 1):
        last = bounds[b + 1]
        for i in range(bounds[b], last):
            if fixed[i]:
                continue
            for k in range(start[i], start[i + 1]):
                j = index[k]
                if (j > i) & (j < last):
                    if not fixed[j]:
                        for m in range(start[j], start[j + 1]):
                            if index[m] == i:
                                twin[k] = m
                                twin[m] = k
                                break
    return twin


@njit(cache=True)
def max_displacement_squared(x, x_built, fixed, box_len):
    """Largest squared displacement of a free particle since the list was built (minimum image)."""
    worst = 0.0
    for i in range(x.shape[0]):
        if fixed[i]:
            continue
        dx = minimum_image(x[i, 0] - x_built[i, 0], box_len[0])
        dy = minimum_image(x[i, 1] - x_built[i, 1], box_len[1])
        dz = minimum_image(x[i, 2] - x_built[i, 2], box_len[2])
        d2 = dx * dx + dy * dy + dz * dz
        worst = d2 if d2 > worst else worst
    return worst


@njit(cache=True)
def list_gaps(x_built, radius, box_len, start, index):
    """Per list entry k (row i lists j = index[k]), the gap r_ij - R_i - R_j at the positions the list was built
    at (minimum image): what `near_entries` filters on and `balanced_blocks` counts the contacts by."""
    gap = np.empty(index.shape[0], np.float64)
    for i in range(start.shape[0] - 1):
        for k in range(start[i], start[i + 1]):
            j = index[k]
            dx = minimum_image(x_built[i, 0] - x_built[j, 0], box_len[0])
            dy = minimum_image(x_built[i, 1] - x_built[j, 1], box_len[1])
            dz = minimum_image(x_built[i, 2] - x_built[j, 2], box_len[2])
            gap[k] = math.sqrt(dx * dx + dy * dy + dz * dz) - (radius[i] + radius[j])
    return gap


# what a free particle's row costs the force kernel, in units of a listed entry's overlap test: a contact is
# evaluated and summed (bench bed: about 6 tests' worth), the particle itself summed and kicked
ROW_COST, CONTACT_COST = 8, 6


@njit(cache=True)
def balanced_blocks(start, gap, fixed, count):
    """`count` blocks of consecutive particles (bounds: block b is bounds[b]..bounds[b+1]-1) of about equal work
    for the force kernel: each free particle weighs ROW_COST, its listed entries one each and those touching
    where the list was built (gap < 0) CONTACT_COST more; a fixed one weighs one. The threads share blocks of
    equal counts, so equal work per block is equal work per thread wherever a bed's surface, a dilute region or
    the particles' order would make some blocks lighter. A function of the list and the positions it was built
    at, so a resumed run gets the same blocks, and of no thread count, so neither do the bits."""
    n = start.shape[0] - 1
    weight = np.empty(n, np.int64)  # cumulative: weight[i] for the particles before i
    total = 0
    for i in range(n):
        weight[i] = total
        cost = 1
        if not fixed[i]:
            cost = ROW_COST + start[i + 1] - start[i]
            for k in range(start[i], start[i + 1]):
                cost += CONTACT_COST if gap[k] < 0.0 else 0
        total += cost
    bounds = np.empty(count + 1, np.int64)
    bounds[0] = 0
    i = 0
    for b in range(1, count):
        share = (total * b) // count
        while i < n and weight[i] < share:
            i += 1
        least = bounds[b - 1] + 1  # no block empty, none past the end
        most = n - (count - b)
        i = i if i > least else least
        i = i if i < most else most
        bounds[b] = i
    bounds[count] = n
    return bounds


@njit(cache=True)
def near_entries(tested_start, tested, gap, held, reach):
    """The tested entries that can touch while no particle is further than reach / 2 from where the list was
    built, in list order (near_start, near): those whose gap then (`list_gaps`, per list entry) was under
    `reach` (two particles each moved by at most d close a gap by at most 2 d), and those whose spring is marked
    as holding something (`held`, per list entry; empty without history), so that a contact that ends is still
    seen ending."""
    n = tested_start.shape[0] - 1
    near_start = np.empty(n + 1, np.int64)
    near = np.empty(tested.shape[0], np.int64)
    marked = held.shape[0] > 0
    count = 0
    for i in range(n):
        near_start[i] = count
        for t in range(tested_start[i], tested_start[i + 1]):
            k = tested[t]
            keep = gap[k] < reach
            if marked:
                keep = keep | (held[k] != 0)
            near[count] = k  # written either way, the count advanced by the test: no branch to mispredict
            count += 1 if keep else 0
    near_start[n] = count
    return near_start, near  # not sliced: the rows' bounds say where it ends, and one array type

