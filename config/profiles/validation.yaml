# Validation profile of diesel-ros compare: NN_U is trained from several starts and the
# start that tracks speed best here is kept (docs/COMPARE.md). No evaluation profile
# repeats it: tip-ins and tip-outs between levels that neither the training profile nor
# the evaluation profiles hold (1300, 1400, 1600, 1800, 2100 rpm).
sample_time: 0.1
initial_speed: 1300
segments:
  - {hold: 3}
  - {step: 1800, hold: 4}
  - {step: 1400, hold: 4}
  - {step: 2100, hold: 4}
  - {step: 1600, hold: 3}
opacity:
  limit: 1.0
  transient_window: 2.0
