"""The LIGGGHTS engine (granval.liggghts_inputs), beside the Numba engine and never importing it: input decks
(*.in), `render.render_scene` (scene -> runnable folder, its numbers from `granval.physics`) and
`runner.run_liggghts` (run it, convert the dump into the H5MD trajectory both engines write)."""
