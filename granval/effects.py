"""Which physics a scene switches on (engine-neutral): the Numba engine compiles kernels for exactly these effects
and nothing else, `granval plan` and the LIGGGHTS run's attributes describe them."""
from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from granval.scene import Scene

TANGENTIAL_CODE = {"none": 0, "static": 1, "history": 2, "staticcap": 3}
VARIANT_CODE = {"paper": 0, "liggghts": 1, "lammps": 2}
INTEGRATOR_CODE = {"verlet": 0, "rk2": 1}


@dataclass(frozen=True)
class Effects:
    """Compile-time switches; two scenes with equal Effects share compiled kernels."""
    tangential: int   # 0 none, 1 static (Eq. 16), 2 history (Eqs. 12-15), 3 Eq. 16 capped at sticking (not the paper's)
    variant: int      # 0 paper laws, 1 LIGGGHTS hooke/stiffness laws, 2 LAMMPS gran/hooke laws
    integrator: int   # 0 velocity Verlet, 1 RK2 (Heun)
    planes: bool
    segments: bool
    fixed_particles: bool
    periodic: bool
    drag: bool
    gravity: bool
    # the [sink]: not a switch of the kernels (a removed bead is a fixed one out of every free bead's reach,
    # solver/sink.py), so two scenes that differ only by it share their compiled kernels
    sink: bool = False

    @property
    def rotation(self) -> bool:
        """Torque and angular velocity exist only when a tangential force can create them (Eqs. 2, 4)."""
        return self.tangential != 0

    @property
    def history(self) -> bool:
        return self.tangential == 2

    @property
    def walls(self) -> bool:
        return self.planes or self.segments

    def describe(self) -> list[str]:
        names = {0: "none", 1: "static friction (Eq. 16)", 2: "tangential spring with history (Eqs. 12-15)",
                 3: "static friction capped at sticking within a step (Eq. 16 changed: not the paper's discrete model)"}
        lines = [f"tangential model: {names[self.tangential]}",
                 f"force laws: {('paper (Eqs. 5-16)', 'LIGGGHTS hooke/stiffness', 'LAMMPS gran/hooke')[self.variant]}",
                 f"integrator: {'RK2 (Heun)' if self.integrator else 'velocity Verlet'}",
                 f"rotation and torque: {'on' if self.rotation else 'off (frictionless: no rotation arrays)'}",
                 f"contact history storage: {'on' if self.history else 'off'}"]
        for flag, name in [(self.planes, "plane walls"), (self.segments, "plane segments"),
                           (self.fixed_particles, "fixed particles"), (self.periodic, "periodic boundaries"),
                           (self.drag, "drag zone (Eq. 18)"), (self.gravity, "gravity"),
                           (self.sink, "sink (free beads below [sink] below_y leave the run)")]:
            lines.append(f"{name}: {'on' if flag else 'off'}")
        return lines


def effects_of(scene: Scene) -> Effects:
    # With mu = 0 both tangential models give exactly zero force, so a frictionless scene compiles none.
    tangential = TANGENTIAL_CODE[scene.contact.tangential] if scene.material.friction > 0.0 else 0
    return Effects(tangential=tangential,
                   variant=VARIANT_CODE[scene.contact.variant],
                   integrator=INTEGRATOR_CODE[scene.time.integrator],
                   planes=bool(scene.planes), segments=bool(scene.segments),
                   fixed_particles=bool(scene.particles.fixed.any()),
                   periodic=scene.box is not None and any(scene.box.periodic),
                   drag=scene.drag is not None,
                   gravity=bool(abs(scene.gravity).sum() > 0.0),
                   sink=scene.sink is not None)
