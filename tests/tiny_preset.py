"""A `tiny` preset of the channel scenes (a few hundred beads, a quarter second), appended to a copy of a scene
file: the pipeline, launcher and plan tests run it."""

TINY = """
[presets.tiny]            # the pipeline test: a few hundred beads in the hopper, a quarter of a second
contact.normal_stiffness = 2.0e3
time.steps_per_collision = 20
time.duration = 0.25
time.output_interval = 0.011111111111111111
box.lo = [-0.025, -0.015, 0.0]
box.hi = [0.025, 0.07, 0.0218]
hopper.slit = 0.009
sample.count = 300
sample.region_hi = [{x_hi}, 0.065, 0.0218]
drag.lo = [-0.025, 0.05, 0.0]
drag.hi = [0.025, 0.07, 0.0218]
drag.terminal_velocity = 0.3
settle.duration = 0.5       # the cap: these beds come to rest by about 0.27 s
settle.rest_speed = 0.05
statistics.y_window = [0.005, 0.03]
statistics.start = 0.05
"""
