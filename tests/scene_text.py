"""Build scene TOML text for tests, so each test states only the parameters it is about."""
from __future__ import annotations


def _vec(v) -> str:
    return "[" + ", ".join(repr(float(c)) for c in v) + "]"


def scene_toml(*, particles, planes=(), segments=(), box=None, drag=None, density=2600.0, restitution=0.97,
               friction=0.092, normal_stiffness=1.0e5, tangential="history", tangential_stiffness=None,
               tangential_damping=0.0, variant="paper", steps_per_collision=50, integrator="verlet",
               duration=1e-3, output_interval=1e-5, gravity=(0.0, 0.0, 0.0), skin=None) -> str:
    """particles: dicts with position, velocity, angular_velocity, radius, fixed (all but position optional)."""
    lines = ["[material]", f"density = {density!r}", f"restitution = {restitution!r}", f"friction = {friction!r}",
             "[contact]", f"normal_stiffness = {normal_stiffness!r}", f'tangential = "{tangential}"']
    if tangential_stiffness is not None:
        lines.append(f"tangential_stiffness = {tangential_stiffness!r}")
    lines += [f"tangential_damping = {tangential_damping!r}", f'variant = "{variant}"',
              "[time]", f"steps_per_collision = {steps_per_collision!r}", f'integrator = "{integrator}"',
              f"duration = {duration!r}", f"output_interval = {output_interval!r}",
              "[gravity]", f"acceleration = {_vec(gravity)}"]
    if skin is not None:
        lines += ["[neighbours]", f"skin = {skin!r}"]
    if box is not None:
        lo, hi, periodic = box
        lines += ["[box]", f"lo = {_vec(lo)}", f"hi = {_vec(hi)}",
                  "periodic = [" + ", ".join("true" if p else "false" for p in periodic) + "]"]
    if drag is not None:
        lo, hi, vt = drag
        lines += ["[drag]", f"lo = {_vec(lo)}", f"hi = {_vec(hi)}", f"terminal_velocity = {vt!r}"]
    for point, normal in planes:
        lines += ["[[walls.plane]]", f"point = {_vec(point)}", f"normal = {_vec(normal)}"]
    for corner, e1, e2 in segments:
        lines += ["[[walls.segment]]", f"corner = {_vec(corner)}", f"edge1 = {_vec(e1)}", f"edge2 = {_vec(e2)}"]
    for p in particles:
        lines += ["[[particles]]", f"position = {_vec(p['position'])}",
                  f"velocity = {_vec(p.get('velocity', (0, 0, 0)))}",
                  f"angular_velocity = {_vec(p.get('angular_velocity', (0, 0, 0)))}",
                  f"radius = {float(p.get('radius', 0.0015))!r}"]
        if p.get("fixed"):
            lines.append("fixed = true")
    return "\n".join(lines) + "\n"
