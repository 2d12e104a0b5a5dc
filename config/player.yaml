player:
  ros__parameters:
    use_sim_time: true
    bag: ""              # bag directory to replay; required
    mode: timed          # timed (rate factor), fast, lockstep (paced by pace_topic)
    rate: 1.0
    publish_clock: true
    pace_topic: /engine/speed
