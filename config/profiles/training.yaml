# Training profile of `diesel-ros compare`: the neural controller learns online on this one
# and is evaluated on the others only (fig11, tip_in_out, ramps); the baseline's PI gains
# are tuned on it too. Its speeds and step sizes differ from every evaluation profile.
sample_time: 0.1
initial_speed: 1100
segments:
  - {hold: 3}
  - {step: 1500, hold: 4}
  - {step: 1900, hold: 4}
  - {step: 1300, hold: 3}
  - {ramp: 2100, duration: 2, hold: 4}
  - {step: 1500, hold: 3}
  - {step: 2300, hold: 4}
opacity:
  limit: 1.0
  transient_window: 2.0
