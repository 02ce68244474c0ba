"""Particle velocities as the paper measures them: frame-to-frame displacement at 30 frames/s (Section 3.3).

Natarajan et al. (1995) tracked particles over images taken at 30 fps and the paper computes DEM velocities "by the
same technique", so the stored instantaneous velocities are NOT used: a velocity is the displacement between two
frames 1/30 s apart divided by their time difference. This filters out collisional rattling faster than 1/30 s, which
is exactly what the experiment could not see, so u' and v' are comparable with the measurements.

Choice: each velocity is assigned to the MIDPOINT of the two positions (and the midpoint time). The displacement is a
centred difference there, so the velocity and the place it is binned at agree to second order; assigning it to the
first frame would shift every sample by half a displacement downstream (about v/60 s, 2 mm in the channel flow).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from granval.trajectory import Trajectory

PAPER_FRAME_RATE = 30.0   # frames per second of the experiment's camera (Section 3.3)
STRIDE_TOLERANCE = 0.01   # the stored output interval must divide 1/30 s to within 1 %


@dataclass
class DisplacementVelocities:
    """Velocity samples of the free particles, one row per pair of consecutive 30 fps frames.

    time      (M,)       midpoint time of each frame pair, s
    position  (M, n, 3)  midpoint position, wrapped back into periodic boxes, m
    velocity  (M, n, 3)  displacement / time difference, m/s
    frames    (M + 1,)   indices of the stored frames used (every `stride`-th from the first)
    particles (n,)       indices of the free (not fixed) particles the columns refer to
    interval  float      time between the frames of a pair, s (1/30 s within 1 %)
    """
    time: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    frames: np.ndarray
    particles: np.ndarray
    stride: int
    interval: float


def output_interval(time: np.ndarray) -> float:
    """The (uniform) time between stored frames; raises if the frames are not evenly spaced."""
    if len(time) < 2:
        raise ValueError("the trajectory has fewer than 2 frames: no displacement can be taken")
    steps = np.diff(time)
    dt = float(np.median(steps))
    if dt <= 0 or np.max(np.abs(steps - dt)) > 1e-6 * dt:
        raise ValueError(f"stored frames are not evenly spaced in time (intervals {steps.min():g}-{steps.max():g} s)")
    return dt


def frame_stride(time: np.ndarray, frame_rate: float = PAPER_FRAME_RATE,
                 tolerance: float = STRIDE_TOLERANCE) -> int:
    """Whole number of stored frames closest to 1/frame_rate; raises if it misses 1/frame_rate by more than 1 %."""
    dt = output_interval(time)
    target = 1.0 / frame_rate
    stride = max(1, int(round(target / dt)))
    if abs(stride * dt - target) > tolerance * target:
        raise ValueError(
            f"the stored output interval {dt:g} s does not divide 1/{frame_rate:g} s = {target:g} s within "
            f"{tolerance:.0%} (the nearest stride, {stride} frames, gives {stride * dt:g} s); store frames at "
            f"1/({frame_rate:g} k) s, e.g. output_interval = {target / max(1, round(target / dt)):.6g} s")
    return stride


def wrap(position: np.ndarray, box_lo: np.ndarray, box_hi: np.ndarray, periodic) -> np.ndarray:
    """Positions folded back into the box along periodic axes (other axes untouched)."""
    out = np.array(position, float, copy=True)
    for axis in range(3):
        if periodic[axis]:
            length = box_hi[axis] - box_lo[axis]
            out[..., axis] = box_lo[axis] + np.mod(out[..., axis] - box_lo[axis], length)
    return out


def displacement_velocities(traj: Trajectory, *, frame_rate: float = PAPER_FRAME_RATE,
                            tolerance: float = STRIDE_TOLERANCE, t_start: float = 0.0) -> DisplacementVelocities:
    """Velocities of the free particles from displacements between frames 1/frame_rate apart (Section 3.3).

    Frames are taken every `stride` stored frames from the first at or after `t_start` (use it to skip the start-up
    transient); positions are unwrapped with the image counts, so a particle re-entering through a periodic
    boundary keeps its true displacement.
    """
    stride = frame_stride(traj.time, frame_rate, tolerance)
    first = int(np.searchsorted(traj.time, t_start - 1e-9 * stride * output_interval(traj.time)))
    frames = np.arange(first, len(traj.time), stride)
    if len(frames) < 2:
        raise ValueError(f"fewer than two 1/{frame_rate:g} s frames after t = {t_start:g} s "
                         f"(trajectory ends at {traj.time[-1]:g} s)")
    particles = np.flatnonzero(~traj.fixed)
    unwrapped = traj.unwrapped_position[frames][:, particles]
    t = traj.time[frames]
    dt = np.diff(t)
    velocity = np.diff(unwrapped, axis=0) / dt[:, None, None]
    midpoint = wrap(0.5 * (unwrapped[1:] + unwrapped[:-1]), traj.box_lo, traj.box_hi, traj.periodic)
    return DisplacementVelocities(time=0.5 * (t[1:] + t[:-1]), position=midpoint, velocity=velocity,
                                  frames=frames, particles=particles, stride=stride, interval=float(np.mean(dt)))
