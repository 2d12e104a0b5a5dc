# Evaluation profile: ramps. Speed references that rise over seconds instead of in one
# sample, as a vehicle accelerating, and a slow ramp down; the boost has time to build,
# so a good controller can follow with little smoke.
sample_time: 0.1
initial_speed: 1000
segments:
  - {hold: 3}
  - {ramp: 1800, duration: 3, hold: 3}
  - {ramp: 2200, duration: 2, hold: 3}
  - {ramp: 1400, duration: 3, hold: 2}
opacity:
  limit: 1.0
  transient_window: 2.0
