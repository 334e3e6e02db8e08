# Object avoidance (Zhang et al. 2024, as used by Fore et al. 2025 section 2.1): a static
# structure 5 m from the net at 8 m depth inside the school; the vehicle is absent (the camera
# sits on the structure). To reach a commercial-like fish density near the object with few
# agents, this simulates a local 10 m-radius pen section with 500 fish in a 3 m depth band;
# the behaviour model and its parameters are the defaults. The closest-fish distance per step
# (object surface to the nearest fish body) is recorded after a 20 s warm-up.
# The default object is BY (big yellow cylinder, 60 x 60 cm); the test swaps in the six cases.
name: object_avoidance
description: Static 60x60 cm yellow cylinder 5 m from the net at 8 m depth in the school (case BY).
duration_s: 100.0
seed: 11
controller: idle
pen: {radius_m: 10.0, depth_m: 20.0}
current: {mean_m_s: [0.0, 0.0, 0.0], variation_m_s: 0.0}
school:
  n_fish: 500
  depth_min_m: 6.5
  depth_max_m: 9.5
  radial_min_fraction: 0.3
  radial_max_fraction: 0.8
vehicle:
  present: false
  start_position_m: [0.0, 0.0, 1.0]
objects:
  - {name: BY, shape: cylinder, width_m: 0.6, height_m: 0.6, position_m: [5.0, 0.0, 8.0], colour: yellow}
mission: {kind: hold}
metrics: {object_warmup_s: 20.0, observe_every_s: 0.0, density_cell_m: 0.5}
