# Speed reference of the paper's Figure 11 style: accelerations between operating speeds.
sample_time: 0.1
initial_speed: 1000
segments:
  - {hold: 4}
  - {step: 1600, hold: 6}
  - {step: 2000, hold: 6}
  - {step: 1200, hold: 6}
  - {ramp: 1800, duration: 2, hold: 6}
opacity:
  limit: 1.0
  transient_window: 2.0
