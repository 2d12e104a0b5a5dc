# The paper's Figure 11 accelerations, the headline evaluation profile of `diesel-ros compare`:
# 1000 -> 1600 -> 2000 rpm in steps; diesel_ros.signals.reference.acceleration_profile reads this file.
sample_time: 0.1
initial_speed: 1000
segments:
  - {hold: 4}
  - {step: 1600, hold: 6}
  - {step: 2000, hold: 6}
opacity:
  limit: 1.0
  transient_window: 2.0
