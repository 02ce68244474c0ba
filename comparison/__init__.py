"""The statistics (granval.comparison), engine-blind: what the paper measures from a trajectory of either engine
(30 fps velocities, bin profiles, m-dot, the curtain, the draining hopper), their honest errors (Flyvbjerg-Petersen
blocks, replicas) and the Appendix A verdicts; the figures. Reads runs, never an engine."""
