# Latency sweep: how far does each strategy's advantage reach as the cloud moves away?
#
# Question: as the round trip grows from an on-premise edge server (25 ms) to a
# distant region over a congested path (300 ms), and as jitter grows from a clean
# wired link to a busy radio cell, how do idle time, task time and wasted predictions
# of blocking, fixed-horizon caching (NFTC) and SPO change — and at what RTT does
# verified speculation stop paying for the predictions it throws away?
# 6 RTTs × 3 jitter levels × 3 strategies × 2 replicates = 108 episodes.
# Field reference: docs/scenarios.md; running a sweep: docs/running.md.
name: latency_sweep
description: >
  RTT 25-300 ms (split evenly between the links) x normal jitter of 0, 5 and 20 ms
  per link, blocking vs NFTC (K=10) vs SPO (AHS 2..10), stack_blocks, oracle models,
  no outages.
task: stack_blocks

control:
  max_steps: 300       # half the paper's cap: enough for the reach-and-grasp phase

network:
  rtt_ms: 100          # replaced at every sweep point
  distribution: normal # jitter_ms is then the standard deviation of each one-way delay

edge:
  epsilon_base: 20     # the paper's tube radius

strategies:
  blocking: {}
  nftc: {k: 10}
  spo: {k_min: 2, k_max: 10, beta: 1}

seed: 0
replicates: 2          # raise for publication-grade intervals (--replicates 10)

report:
  baselines: [blocking]

sweep:
  network.rtt_ms: [25, 50, 100, 150, 200, 300]
  network.jitter_ms: [0, 5, 20]
