# A standoff sweep for `fishaware tune` (docs/tuning.md): k_BL x horizontal speed limit on the
# net-wall transect, 2 seeds, through the real closed loop, plus the fish-unaware open-loop
# path follower as a reference row. 6 parameter sets x 2 seeds = 12 closed-loop runs.
# Add values to any list (or new planner fields, in a new --out folder) and rerun: finished
# runs are skipped.
name: standoff
scenarios: [net_inspection]
seeds: [0, 1]
loop: [closed_loop, open_loop]
duration_s: null          # each scenario's own budget (net_inspection: 100 s)
quick_duration_s: 30.0    # budget under --quick
rate: 0.0                 # at most this many sim s per wall s (0: as fast as it goes); results do not depend on it
grid:
  standoff_body_lengths: [2.5, 3.8, 5.0]     # k_BL
  max_speed_horizontal_m_s: [0.3, 0.5]
  hard_min_body_lengths: [1.0]
  slowdown_flee_gain: [0.4]
planner: {}               # fixed planner overrides for every closed-loop run
