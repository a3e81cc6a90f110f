# A fleet on one cloud: how does sharing one GPU change each strategy's idle time?
#
# Question: as 1, 4 and then 16 robots in one cell share a single inference slot,
# how much of each robot's time goes to waiting for the cloud, and which strategy
# keeps its robots moving? Blocking asks the cloud once per tick, so its load grows
# with every robot; chunked strategies (NFTC, SPO) ask once per chunk.
# 3 fleet sizes × 3 strategies × 2 replicates = 18 fleet episodes (1 + 4 + 16 robots
# each), 120 executed steps per robot: a few minutes on a laptop.
# Field reference: docs/scenarios.md (cloud.robots, cloud.batch_window_ms).
name: fleet
description: >
  1, 4 and 16 robots on one cloud slot with 5 ms request batching, 40 ms RTT,
  stack_blocks, blocking vs NFTC (K=10) vs SPO (AHS 2..10); every robot has its own
  world, task seed and links; the robots share their cell's outages.
task: stack_blocks

control:
  max_steps: 120       # per robot: short, so the 16-robot points stay quick

network:
  rtt_ms: 40           # an edge-cloud data centre over a good access network

outages:
  mode: buffer
  sources:
    # handovers of the whole cell (cloud.shared_outages): every robot loses the link at once
    - kind: poisson
      rate_hz: 0.25
      duration: {distribution: uniform, low_ms: 30, high_ms: 150}

cloud:
  servers: 1           # one GPU for the whole fleet
  base_ms: 10.0
  per_step_ms: 2.0
  robots: 1            # replaced at every sweep point
  shared_outages: true # one cell: one outage schedule for every robot
  batch_window_ms: 5.0 # requests arriving within 5 ms of a batch's first are served together
  batch_cost: {base_ms: 10.0, per_request_ms: 1.0}  # 10 + 1·n + 2·K_max ms for n requests

strategies:
  blocking: {}
  nftc: {k: 10}
  spo: {k_min: 2, k_max: 10, beta: 1}

seed: 0
replicates: 2

report:
  baselines: [blocking]

sweep:
  cloud.robots: [1, 4, 16]
