# Parameters of the engine node (ros2 run diesel_ros engine --ros-args --params-file config/engine.yaml).
# Every EngineConfig field (diesel_ros/engine/params.py) is a parameter of the same name.
engine:
  ros__parameters:
    use_sim_time: true
    mode: lockstep          # lockstep: one sample per command; realtime: wall timer at 1/Ts
    plant: physics          # physics (virtual engine) or neural (identified model)
    model: ""               # model directory for plant: neural
    max_samples: 0          # stop advancing after this many samples (0: never)
    republish_period: 1.0   # lockstep: every this many s, re-send sample 0 to newly matched nodes
    command_timeout: 0.5    # realtime: s without a fresh command before the limp-home governor takes over (0: off)
    executor: single        # single (SingleThreadedExecutor) or events (EventsExecutor: faster lockstep)
    sample_time: 0.1        # Ts, s
    initial_pump_position: 0.3
    load_c: 0.0175          # fan-law load torque c*w^2, N m s^2/rad^2
    noise_speed: 0.0        # measurement noise std, rpm
    noise_intake_pressure: 0.0  # kPa
    noise_opacity: 0.0      # %
    noise_seed: 0
