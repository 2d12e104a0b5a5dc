# Evaluation profile: tip-in / tip-out. The driver stamps on the pedal and lifts off again:
# large steps up from part load and back down, so the controller must accelerate from a
# low boost pressure (the smoky case) and then shed fuel without undershooting.
sample_time: 0.1
initial_speed: 1200
segments:
  - {hold: 3}
  - {step: 1900, hold: 4}
  - {step: 1200, hold: 4}
  - {step: 1700, hold: 4}
opacity:
  limit: 1.0
  transient_window: 2.0
