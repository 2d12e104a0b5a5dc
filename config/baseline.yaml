baseline:
  ros__parameters:
    use_sim_time: true
    kp: 0.0015           # pump position per rpm
    ti: 0.4              # s
    sample_time: 0.1
    initial_integral: 0.3
    lambda_min: 1.2      # smoke-limiter map: fuel <= air / (AFs * lambda_min)
    stale_periods: 10    # a begun sample missing topics this long is given up
