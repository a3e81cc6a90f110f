# Disturbance: does the ε-tube notice a real divergence as soon as it happens?
#
# Question: a push on a task object is a divergence with a known start. With the paper's
# state tube (ε = 20) and with the residual tube (ε auto), what share of small, medium
# and large pushes does a verified strategy catch with a miss within 3 ticks (60 ms),
# and how soon (design.md §5.6)? The report's "Detection of pushes" table answers it;
# docs/strategies.md gives the measured rates.
# 2 tasks × 2 tubes × 3 push sizes × hold watch off/on × 2 strategies × 2 replicates
# = 96 episodes.
# Field reference: docs/scenarios.md; running a sweep: docs/running.md.
name: disturbance
description: >
  insert_onto_square_peg and put_groceries_in_cupboard at 50 Hz, RTT 150 ms +- 30 ms,
  the paper's edge drift, Poisson pushes on the task's movable objects (1 per second,
  random horizontal direction) of 0.004, 0.015 and 0.04 N s (5, 19 and 50 cm/s on the
  80 g ring), NFTC and SPO under the state tube (epsilon 20) and the residual tube
  (epsilon auto); the first 15 s of each episode.
task: insert_onto_square_peg   # swept below

control:
  rate_hz: 50
  max_steps: 600
  time_limit_s: 15     # detection needs pushes while the arm works, not a finished task

network:
  uplink: "delay 75ms 15ms"
  downlink: "delay 75ms 15ms"

edge:
  epsilon_base: 20     # swept below with the tube's kind
  calibration: {kind: state}

drift:                 # paper_oracle's drift, and the pushes
  actuation_noise_rad_s: 0.01
  sensor_noise: {joint_pos_rad: 0.0005, joint_vel_rad_s: 0.002, object_pos_m: 0.001}
  friction_scale: 0.8
  mass_scale: 1.2
  # An object, not the arm: the arm's velocity servo undoes most of a push on the end
  # effector within the tick (this file's first form measured it; docs/strategies.md).
  pushes: {rate_hz: 1.0, impulse_ns: 0.015, targets: [ring]}

strategies:
  nftc: {k: 10}
  spo: {k_min: 2, k_max: 10, beta: 1}

seed: 0
replicates: 2

report:
  baselines: [nftc]

sweep:
  zip:
    - task: [insert_onto_square_peg, put_groceries_in_cupboard]
      drift.pushes.targets:
        - [ring]
        - [crackers, chocolate_jello, strawberry_jello, soup, spam, mustard, sugar]
    - edge.calibration.kind: [state, residual]
      edge.epsilon_base: [20, auto]
  drift.pushes.impulse_ns: [0.004, 0.015, 0.04]   # small, medium, large
  # the hold watch (design.md §5.7): a world held at rest is checked as well, on the
  # movable objects, in the tube's epsilon (the residual tube's chi2 one)
  edge.hold_watch: [false, true]
