"""The LIGGGHTS engine: input decks (*.in), `render.render_scene` (scene -> runnable folder) and
`runner.run_liggghts` (run it, convert the dump into the H5MD trajectory both engines write)."""
