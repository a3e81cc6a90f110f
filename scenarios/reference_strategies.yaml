# The three public projects' strategies beside the paper's, each at its reference's own
# size, on the paper's network: LeRobot's async inference (its client and server) at
# LeRobot's chunk of 50 and at spo-des's default 10, ACT's temporal ensembling at ACT's
# chunk of 100 and at spo-des's default 10, and RTC's schedule; NFTC and SPO as the
# paper runs them. How each one follows its reference, line by line: docs/strategies.md,
# "Fidelity to the references".
name: reference_strategies
description: >
  stack_blocks at 50 Hz over the paper's WAN (75 ms +- 15 ms each way) with the paper's
  edge drift and epsilon 20: NFTC, SPO, async_threshold at 10 and at LeRobot's 50
  actions, temporal_ensemble at k 10 and at ACT's k 100, frozen_prefix_blend; 10
  replicates each.
task: stack_blocks

control:
  rate_hz: 50
  max_steps: 600
  time_limit_s: 120

network:
  uplink: "delay 75ms 15ms"
  downlink: "delay 75ms 15ms"

cloud:
  # temporal_ensemble sends a query on every tick (ACT's scheme assumes inference
  # faster than the control rate). With the default cost model, 10 ms + 2 ms per step,
  # one query of ACT's 100 steps takes 210 ms, so one server would fall further behind
  # every tick. 12 servers serve 57 such queries a second, more than the 50 it sends.
  # The other strategies have one request in flight, so the count changes nothing for
  # them.
  servers: 12

model:
  kind: oracle

edge:
  epsilon_base: 20

drift:
  actuation_noise_rad_s: 0.01
  sensor_noise: {joint_pos_rad: 0.0005, joint_vel_rad_s: 0.002, object_pos_m: 0.001}
  friction_scale: 0.8
  mass_scale: 1.2

strategies:
  nftc: {k: 10}
  spo: {k_min: 2, k_max: 10, beta: 1}
  async_threshold: {}          # spo-des's defaults: 10 actions, threshold 0.5, weighted_average
  # LeRobot's own example size (robot_client.py's usage: --actions_per_chunk=50; the
  # field has no default): 1 s of actions per chunk at 50 Hz, several round trips.
  async_threshold_lerobot: {strategy: async_threshold, actions_per_chunk: 50}
  temporal_ensemble: {k: 10}
  # ACT's own chunk (its README trains with --chunk_size 100; LeRobot's ACT default is
  # 100 too): 2 s of predictions per query, so a reply 150-250 ms late still covers
  # the ticks ahead, where k 10 leaves the robot holding for most of each round trip.
  temporal_ensemble_act: {strategy: temporal_ensemble, k: 100}
  frozen_prefix_blend: {}      # H 30, s 15: overlaps at 150 +- 30 ms (docs/strategies.md)

seed: 0
replicates: 10

report:
  baselines: [nftc]
