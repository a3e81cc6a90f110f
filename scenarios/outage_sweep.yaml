# Outage sweep: what do handovers cost, and which strategy rides them out?
#
# Question: on a 5G-like link (RTT 60 ms) that is interrupted by handovers, how do
# the handover rate (from a parked robot to one crossing small cells every second)
# and the length of each interruption (a fast 30 ms X2 handover to a 300 ms one)
# change idle time and task time — is a longer speculative horizon (SPO, NFTC) enough
# to bridge an interruption, and when does the cache run dry and the arm hold?
# 3 rates × 3 lengths × 3 strategies × 2 replicates = 54 episodes.
# Field reference: docs/scenarios.md; running a sweep: docs/running.md.
name: outage_sweep
description: >
  RTT 60 ms with 3 ms normal jitter per link; Poisson handovers at 0.25, 0.5 and 1 per
  second, each a fixed 30, 100 or 300 ms interruption on both links (buffered);
  blocking vs NFTC (K=10) vs SPO (AHS 2..10), stack_blocks, oracle models.
task: stack_blocks

control:
  max_steps: 300

network:
  rtt_ms: 60
  jitter_ms: 3
  distribution: normal

outages:
  mode: buffer         # held at the gate and delivered when it reopens
  sources:
    - kind: poisson
      rate_hz: 0.25    # replaced at every sweep point
      duration_ms: 100 # replaced at every sweep point

edge:
  epsilon_base: 20

strategies:
  blocking: {}
  nftc: {k: 10}
  spo: {k_min: 2, k_max: 10, beta: 1}

seed: 0
replicates: 2

report:
  baselines: [blocking]

sweep:
  outages.sources[0].rate_hz: [0.25, 0.5, 1.0]
  outages.sources[0].duration_ms: [30, 100, 300]
