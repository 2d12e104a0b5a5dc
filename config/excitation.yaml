excitation:
  ros__parameters:
    use_sim_time: true
    signal: aprbs        # aprbs, prbs, steps, chirp
    seed: 0
    sample_time: 0.1
    low: 0.1             # pump position range
    high: 0.9
    min_hold: 0.5        # s (aprbs, prbs)
    max_hold: 6.0
