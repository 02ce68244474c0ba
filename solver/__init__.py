"""The Numba engine (granval.solver), one of the two engines above the ground floor: a scene's arrays
(`engine.build_model`), kernels specialised on its effects (`specialise`, `kernels`, `laws`, `neighbours`,
`geometry`), the run with its guards and checkpoints (`engine.run_scene`, `guards`, `checkpoint`). It takes its
physics from `granval.physics` and never imports the LIGGGHTS engine."""
