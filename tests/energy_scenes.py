"""Tiny scenes for the energy budget (tests/solver/test_solver_energy_budget.py): a settling bed, a discharging channel
recycled through a periodic axis with a drag zone, and a flow over a rough wall of fixed beads.

All three switch on the same effects (plane walls, segments, fixed beads, periodic axes, drag, gravity), so each
tangential model and integrator compiles one kernel set for all of them.
"""
from __future__ import annotations

import numpy as np

from scene_text import scene_toml

R = 0.0015
COMMON = dict(density=2600.0, normal_stiffness=2.0e3, tangential_damping=0.0)


def _jitter(rng, scale):
    return tuple(float(c) for c in rng.uniform(-scale, scale, 3))


def settling_bed(**kw) -> str:
    """12 beads dropped onto a segment floor with two fixed beads, between two plane walls, periodic in z; the
    drag zone sits where they start."""
    rng = np.random.default_rng(1)
    parts = [dict(position=(-0.006 + 0.004 * i + 3e-4 * rng.uniform(), 0.006 + 0.0045 * j, 0.0035 + 0.002 * (i % 2)),
                  velocity=_jitter(rng, 0.05), radius=R * (1 + 0.05 * rng.uniform())) for i in range(4)
             for j in range(3)]
    parts += [dict(position=(-0.004, R, 0.003), radius=R, fixed=True), dict(position=(0.005, R, 0.006), radius=R,
                                                                            fixed=True)]
    return scene_toml(particles=parts, planes=[((-0.009, 0, 0), (1, 0, 0)), ((0.009, 0, 0), (-1, 0, 0))],
                      segments=[((-0.009, 0.0, -0.01), (0.018, 0, 0), (0, 0, 0.026))],
                      box=((-0.01, -0.01, 0.0), (0.01, 0.05, 0.009), (False, False, True)),
                      drag=((-0.01, 0.01, 0.0), (0.01, 0.05, 0.009), 0.3), gravity=(0.0, -9.81, 0.0),
                      duration=0.08, output_interval=0.002, **dict(COMMON, **kw))


def discharging_channel(**kw) -> str:
    """15 beads drain through a 5 mm slit between two segment plates (one fixed bead on the left one), fall
    through the drag zone and are recycled through periodic y onto the plates again."""
    rng = np.random.default_rng(2)
    parts = [dict(position=(-0.0068 + 0.0034 * i + 1e-4 * rng.uniform(), 0.004 + 0.0035 * j, 0.002 + 0.004 * (j % 2)),
                  velocity=_jitter(rng, 0.05), radius=R * (1 + 0.05 * rng.uniform())) for i in range(5)
             for j in range(3)]
    parts += [dict(position=(-0.007, R, 0.004), radius=R, fixed=True)]
    return scene_toml(particles=parts, planes=[((-0.009, 0, 0), (1, 0, 0)), ((0.009, 0, 0), (-1, 0, 0))],
                      segments=[((-0.009, 0.0, -0.01), (0.0065, 0, 0), (0, 0, 0.028)),
                                ((0.0025, 0.0, -0.01), (0.0065, 0, 0), (0, 0, 0.028))],
                      box=((-0.01, -0.03, 0.0), (0.01, 0.02, 0.009), (False, True, True)),
                      drag=((-0.01, -0.03, 0.0), (0.01, -0.012, 0.009), 0.5), gravity=(0.0, -9.81, 0.0),
                      duration=0.1, output_interval=0.002, **dict(COMMON, **kw))


def rough_wall_flow(**kw) -> str:
    """10 beads flowing down a rough floor (a row of fixed beads on a plane), periodic in x (the flow) and z,
    gravity tilted 30 degrees; a drag zone over part of the way."""
    rng = np.random.default_rng(3)
    fixed = [dict(position=(-0.012 + 0.003 * k + 0.0015 * (m % 2), R, 0.0015 + 0.003 * m), radius=R, fixed=True)
             for k in range(8) for m in range(3)]
    parts = [dict(position=(-0.01 + 0.004 * i + 5e-4 * rng.uniform(), 3.2 * R + 0.0033 * j, 0.0015 + 0.003 * (i % 3)),
                  velocity=(0.1, 0, 0), angular_velocity=(0, 0, -10.0), radius=R * (1 + 0.05 * rng.uniform()))
             for i in range(5) for j in range(2)]
    g = 9.81
    return scene_toml(particles=fixed + parts, planes=[((0, 0, 0), (0, 1, 0))],
                      segments=[((-0.02, 0.02, -0.01), (0.04, 0, 0), (0, 0, 0.026))],
                      box=((-0.012, -0.01, 0.0), (0.012, 0.03, 0.009), (True, False, True)),
                      drag=((-0.012, -0.01, 0.0), (-0.004, 0.03, 0.009), 1.0),
                      gravity=(g * np.sin(np.radians(30)), -g * np.cos(np.radians(30)), 0.0),
                      duration=0.05, output_interval=0.002, **dict(COMMON, **kw))


SCENES = {"settling bed": settling_bed, "discharging channel": discharging_channel, "rough wall": rough_wall_flow}
