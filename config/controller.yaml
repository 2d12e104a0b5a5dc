controller:
  ros__parameters:
    use_sim_time: true
    model: ""            # identified model directory ("" = the model shipped in the package)
    weights: ""          # controller directory to start from ("" = fresh network)
    save_weights: ""     # save the learned weights and P here on exit
    eta_op: 0.2          # opacity weighting eta_Op of criterion (22); settable live
    learning: true       # eq. (21) online updates; settable live
    opacity_penalty: two_sided  # two_sided (the paper's (22)) or excess (only Op above Op_ref)
    sample_time: 0.1
    stale_periods: 10    # a begun sample missing topics this long: hold T and warn
    network.hidden: 10
    network.inputs: paper  # paper: eq. (23)'s five inputs; extended: also airflow, P, T(k-1)
    network.opacity_smoothing: 0.65  # a: NN_U reads (and learns on) Op_hat smoothed; 0: eq. (23)'s own
    learning.p0: 10.0    # P0 = p0 * I
    learning.forgetting: 1.0
    learning.law: robust # robust (trust-region step, the default) or paper (eq. (21) as written)
    learning.recurrent_cap: 3.0  # robust law: learn along dT/dW through NN_U's opacity input (cap x dU/dW); 0: dU/dW alone
