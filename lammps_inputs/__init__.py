"""The LAMMPS engine (granval.lammps_inputs), beside the other two engines and importing neither: the input deck
(explicit.in, package data), `render.render_scene` (scene -> runnable folder, its numbers from `granval.physics`)
and `runner.run_lammps` (run `lmp`, convert the dump into the H5MD trajectory every engine writes)."""
