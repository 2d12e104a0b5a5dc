nmpc:
  ros__parameters:
    use_sim_time: true
    model: ""              # identified model directory ("" = the model shipped in the package)
    sample_time: 0.1       # must equal the model's
    horizon: 10            # H, samples; must exceed the model's delay d (4): d + 6
    opacity_weight: 10.0   # weight of the opacity excess over Op_ref (errors /10 %); settable live
    rate_weight: 0.05      # weight of (T(k+j) - T(k+j-1))^2
    mode: lockstep         # the engine's (engine.yaml); lockstep: max_iter is the only budget
    solver: sqp            # sqp (exact Hessian, dense QPs) or ipopt (the first version's)
    qp_solver: daqp        # the SQP's QP solver: daqp, qrqp, qpoases or osqp
    codegen: true          # compile the problem's functions with gcc once (cached)
    max_iter: 50           # solver iterations per start
    max_solve_time: 0.1    # realtime only: s per sample (both starts); slower: shifted plan
    second_start: true     # also start from the steady-state feedforward near reference changes
    init_command: 0.3      # T before the first plan
    stale_periods: 10      # a begun sample missing topics this long: hold T and warn
