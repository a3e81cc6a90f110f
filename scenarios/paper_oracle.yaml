# The setting of the SPO paper (Speculative Policy Orchestration), with the oracle
# policy and world model: the comparison of its main table, reproduced in simulation.
# Field reference: docs/scenarios.md.
name: paper_oracle
description: >
  The paper's setting: 50 Hz control, RTT 150 ms +- 30 ms (netem uniform jitter,
  75 ms +- 15 ms each way), K_min 2, K_max 10, beta 1, epsilon_base 20, at most 600
  executed steps, stack_blocks; blocking, T1SC, NFTC and SPO, 10 replicates each.
task: stack_blocks

control:
  rate_hz: 50          # Δt = 20 ms, the paper's control rate
  max_steps: 600       # the paper's step cap per episode

network:
  # The paper emulated its WAN with `tc netem delay 75ms 15ms` on each direction:
  # netem's default jitter is uniform, so each one-way delay is uniform in 60-90 ms
  # and the round trip is 150 ms ± 30 ms. No loss, no outages, no bandwidth limit.
  uplink: "delay 75ms 15ms"
  downlink: "delay 75ms 15ms"

model:
  kind: oracle         # the expert as policy and a PyBullet replica as world model

edge:
  epsilon_base: 20     # the paper's tube radius, in units of the calibrated (whitened) error

strategies:
  blocking: {}
  t1sc: {}
  nftc: {k: 10}        # the paper's fixed-horizon baseline uses K = 10 = K_max
  spo: {k_min: 2, k_max: 10, beta: 1}
  spo_pipelined: {k_min: 2, k_max: 10, beta: 1}

seed: 0
replicates: 10
