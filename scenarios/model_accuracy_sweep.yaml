# Model-accuracy sweep: how accurate must the world model be for speculation to pay?
#
# Question: the oracle's world model is exact up to the edge's drift. Give its predicted
# states a seeded error of a known size (a degraded oracle, design.md §4.8: the actions
# stay the expert's) and grow that size from nothing to about twice the tube's radius.
# At what error does SPO's idle advantage over blocking halve, and where do NFTC's
# discarded predictions pass SPO's? docs/strategies.md gives the measured answers.
# 7 error sizes × 4 strategies × 2 replicates = 56 episodes.
# Field reference: docs/scenarios.md; running a sweep: docs/running.md.
name: model_accuracy_sweep
description: >
  insert_onto_square_peg at 50 Hz, RTT 150 ms +- 30 ms (netem uniform jitter, 75 ms +- 15
  ms each way), the paper's edge drift, the residual tube with epsilon_base auto by the chi2 rule
  (7.85 here); the oracle's predicted states carry a random-walk error of 0 to 16 W units per
  world-model step (0 to 2 epsilon); blocking, NFTC (K=10), SPO and pipelined SPO.
task: insert_onto_square_peg

control:
  rate_hz: 50
  max_steps: 600
  # blocking needs about 80 s on this task at 150 ms; a model that never passes the
  # tube keeps a verified strategy holding until this limit.
  time_limit_s: 120

network:
  uplink: "delay 75ms 15ms"
  downlink: "delay 75ms 15ms"

model:
  kind: oracle
  prediction_noise:
    size: 0            # replaced at every sweep point: RMS e of one step's error
    growth: random_walk

edge:
  # sqrt(χ²_{d, 0.99}) of the residual tube: 7.85 on this task and drift, the radius the
  # error sizes below are fractions of (the conformal rule would give 11.3 here)
  epsilon_base: auto
  calibration: {kind: residual, epsilon_rule: chi2}

drift:                 # paper_oracle's drift
  actuation_noise_rad_s: 0.01
  sensor_noise: {joint_pos_rad: 0.0005, joint_vel_rad_s: 0.002, object_pos_m: 0.001}
  friction_scale: 0.8
  mass_scale: 1.2

strategies:
  blocking: {}
  nftc: {k: 10}
  spo: {k_min: 2, k_max: 10, beta: 1}
  spo_pipelined: {k_min: 2, k_max: 10, beta: 1}

seed: 0
replicates: 2          # the whole sweep: ≤ 10 min on 2 cores (docs/strategies.md)

report:
  baselines: [blocking]

sweep:
  # In W units per world-model step; ε = 7.85, so 0, 0.13, 0.25, 0.38, 0.51, 1.02, 2.04 ε.
  model.prediction_noise.size: [0, 1, 2, 3, 4, 8, 16]
