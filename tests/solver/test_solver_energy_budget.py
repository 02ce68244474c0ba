"""The energy budget of every Numba run: E_kin + E_grav + E_el + E_diss is constant (docs/verification-benchmarks.md).

Three tiny scenes (tests/energy_scenes.py) for both tangential models and both integrators; the residual must be
small and shrink at the integrator's order from N = 25 to 50 to 100: second order for the history spring (velocity
Verlet and Heun are both second order), first order for static friction, whose Eq. 16 is discontinuous at v_t = 0:
a contact that should stick chatters (its force flips every step) and what the scheme dissipates there is not the
power of a continuous law (docs/verification-benchmarks.md).
"""
import numpy as np
import pytest

from energy_scenes import SCENES
from granval.trajectory import ENERGY_BUDGET


def residual(traj) -> float:
    """Largest drift of the budget over the run, relative to the energy dissipated by its end."""
    total = sum(traj.observables[name] for name in ENERGY_BUDGET)
    return float(np.max(np.abs(total - total[0])) / traj.observables["dissipated_energy"][-1])


@pytest.mark.parametrize("tangential", ["static", "history"])
@pytest.mark.parametrize("integrator", ["verlet", "rk2"])
@pytest.mark.parametrize("scene", list(SCENES))
def test_budget_closes_at_the_integrators_order(run_numba, scene, tangential, integrator):
    residuals = []
    for n in (25, 50, 100):
        traj = run_numba(SCENES[scene](tangential=tangential, integrator=integrator, steps_per_collision=n,
                                       restitution=0.7, friction=0.3))
        obs = traj.observables
        # every mechanism is there: contacts store energy, something dissipates, gravity does work
        assert obs["dissipated_energy"][-1] > 0.1 * abs(obs["gravitational_energy"][-1] - obs["gravitational_energy"][0])
        assert np.all(np.diff(obs["dissipated_energy"]) >= 0.0)
        assert obs["elastic_energy"].max() > 0.0
        residuals.append(residual(traj))
    print(scene, tangential, integrator, residuals)
    order = 2 if tangential == "history" else 1
    assert residuals[2] < (1e-3 if order == 2 else 2e-2), residuals
    # halving dt divides the residual by about 2^order (at least 0.7 of it each time: dense scenes are noisy)
    assert residuals[0] / residuals[1] > 0.7 * 2 ** order and residuals[1] / residuals[2] > 0.7 * 2 ** order, \
        residuals
