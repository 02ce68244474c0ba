"""Made-up statistics of channel runs with known answers (the claims, margins and the report's regime table
read them): a plug whose speed and spread move with friction, empty bins at the walls, Flyvbjerg-Petersen-like
errors."""
import numpy as np

BINS = 14
X = np.linspace(-1.08, 1.08, BINS)
EMPTY = np.abs(X) > 1.0              # outermost bins with no bead in them (NaN), as real profiles have
WALL = (np.abs(X) > 0.9) & ~EMPTY    # the outermost populated bins


def fake_run(rng, *, mu=0.092, e=0.97, v_shift=0.0, vf_shift=0.0, noise=0.0005, replica_shift=0.0):
    """One run's statistics: a plug whose speed grows 0.3 m/s per unit of lost friction, u' at the walls, v' and
    beta moving with mu too, v' raised by `vf_shift`; e and <u> move with nothing; each bin with
    Flyvbjerg-Petersen-like errors `noise`."""
    plug = 0.094 + 0.3 * (0.092 - mu) + v_shift + replica_shift
    shape = 1.0 - 0.1 * X ** 2
    truth = {
        "v_mean": -plug * shape, "u_mean": np.zeros(BINS),
        "v_fluct": np.full(BINS, 0.0058 + 0.02 * (0.092 - mu) + vf_shift),
        "u_fluct": 0.0030 + 0.02 * (0.092 - mu) * WALL, "beta": np.full(BINS, 0.60 - 0.5 * (0.092 - mu))}
    rel = {"v_mean": noise, "u_mean": noise, "v_fluct": noise / 10, "u_fluct": noise / 10, "beta": noise}
    est = {"x_over_W": list(X)}
    truth = {q: np.where(EMPTY, np.nan, v) for q, v in truth.items()}      # the bins at the walls hold no bead
    for q, value in truth.items():
        se = np.where(EMPTY, np.nan, rel[q])
        est[q] = dict(value=list(value + se * rng.normal(size=BINS)), se=list(se), dof=[30] * BINS,
                      plateau=[True] * BINS)
    flow = 0.5 * plug / 0.094
    est["mass_flow_rate"] = dict(value=[flow + 0.002 * rng.normal()], se=[0.002], dof=[30], plateau=[True])
    return {"estimates": est, "info": dict(friction=mu, restitution=e, run_seconds=10.0, compile_seconds=1.0)}
