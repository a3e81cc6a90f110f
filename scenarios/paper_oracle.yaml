# The setting of the SPO paper (Speculative Policy Orchestration), with the oracle
# policy and world model: the comparison of its main table (Table II), reproduced in
# simulation on all three tasks. Field reference: docs/scenarios.md; our table beside
# the paper's, and why they differ: docs/paper_comparison.md.
name: paper_oracle
description: >
  The paper's setting on its three tasks: 50 Hz control, RTT 150 ms +- 30 ms (netem
  uniform jitter, 75 ms +- 15 ms each way), K_min 2, K_max 10, beta 1, epsilon_base 20,
  at most 600 executed steps (3000 for groceries); blocking, T1SC, NFTC and SPO (and our
  pipelined SPO), 10 replicates each, with edge drift in the contact phases.
task: stack_blocks     # swept below

control:
  rate_hz: 50          # Δt = 20 ms, the paper's control rate
  max_steps: 600       # the paper's step cap (groceries: 3000, in the sweep)
  # A generous 300 s of simulated time for every task: long enough for blocking to
  # finish the short tasks, so the table shows how long each strategy takes, not only
  # whether it beat a clock (docs/paper_comparison.md discusses the paper's caps).
  time_limit_s: 300

network:
  # The paper emulated its WAN with `tc netem delay 75ms 15ms` on each direction:
  # netem's default jitter is uniform, so each one-way delay is uniform in 60-90 ms
  # and the round trip is 150 ms ± 30 ms. No loss, no outages, no bandwidth limit.
  uplink: "delay 75ms 15ms"
  downlink: "delay 75ms 15ms"

model:
  kind: oracle         # the expert as policy and a PyBullet replica as world model
  # The paper's oracle is a perfect predictor: the replica starts each request from the
  # edge world's complete simulator state (contacts and warm start included), so every
  # divergence the tube finds is execution drift (design.md §4.10).
  sync: exact

edge:
  # The paper's tube radius. Our W whitens each component by its spread over expert
  # runs (floored at about 1 cm / 0.1 rad/s), so 20 is a wide tube here: it is broken
  # by contact events (grasp, placement, insertion), not by free-space drift.
  epsilon_base: 20

drift:
  # Execution drift so that the verifier has work to do where contact makes the
  # replica and the real world part: the edge's objects are 20% lighter-gripping and
  # heavier than the cloud's model, with actuation noise of ~2% of a typical 0.5 rad/s
  # joint speed and a camera-grade (1 mm) object tracker.
  actuation_noise_rad_s: 0.01
  sensor_noise: {joint_pos_rad: 0.0005, joint_vel_rad_s: 0.002, object_pos_m: 0.001}
  friction_scale: 0.8
  mass_scale: 1.2

strategies:
  blocking: {}
  t1sc: {}
  nftc: {k: 10}        # the paper's fixed-horizon baseline uses K = 10 = K_max
  spo: {k_min: 2, k_max: 10, beta: 1}
  spo_pipelined: {k_min: 2, k_max: 10, beta: 1}   # ours (docs/strategies.md)

sweep:
  # One sweep point per task, with the paper's step caps.
  zip:
    - task: [stack_blocks, insert_onto_square_peg, put_groceries_in_cupboard]
      control.max_steps: [600, 600, 3000]

seed: 0
# The points are three tasks, three different scenes whatever the streams: nothing to
# pair along this axis, so each point keeps the streams of its own index (design.md §6.3).
seeding: per_point
replicates: 10
