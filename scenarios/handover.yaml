# A robot arm on a 5G link to a regional cloud, driving through handovers.
#
# Question: how much idle time and wasted prediction does each strategy pay when the
# link is good most of the time but drops out for tens of milliseconds every few
# seconds (handovers) and, rarely, for seconds (radio-link failures)?
# Field reference: docs/scenarios.md. Defaults not repeated here: 50 Hz control,
# 5 physics substeps, 600 executed steps, 120 s time limit, oracle models whose replica
# starts each request from the observation (model.sync: observation, what a deployed
# real-to-sim model can do; design.md §4.10 says why this scenario keeps it).
name: handover
description: >
  5G link to a regional cloud (RTT ~60 ms with correlated jitter) with Poisson
  handover interruptions (30-150 ms, about one every 4 s) and rare 1-3 s radio-link
  failures; buffered outages; modest edge drift.
task: stack_blocks

network:
  # ~30 ms one way each direction, so RTT ~60 ms: a regional (not edge) data centre
  # reached over a 5G NR access network plus a few hundred km of transport.
  # Jitter is normal with sd 3 ms and 25% correlation between consecutive packets
  # (radio scheduling jitter changes slowly from one packet to the next).
  # Same meaning as `tc qdisc ... netem delay 30ms 3ms 25% distribution normal`.
  netem: "delay 30ms 3ms 25% distribution normal"

outages:
  # A handover interrupts user-plane traffic on both links at once. In `buffer`
  # mode packets are held by the gate and delivered when it reopens (what RLC/PDCP
  # forwarding and a reliable transport do), so they arrive late, not never.
  mode: buffer
  sources:
    # Handovers: Poisson arrivals, about one every 4 s (0.25 Hz — a vehicle-mounted
    # or mobile-base robot crossing small cells). Interruption time uniform in
    # 30-150 ms, covering the measured ranges: LTE X2 handover 30-80 ms, NR 50-150 ms.
    - kind: poisson
      rate_hz: 0.25
      duration: {distribution: uniform, low_ms: 30, high_ms: 150}
    # Radio-link failures: the UE loses the cell and re-establishes the connection.
    # Rare (about one a minute, 1/60 Hz) but long: 1-3 s, uniform.
    - kind: poisson
      rate_hz: 0.016667
      duration: {distribution: uniform, low_ms: 1000, high_ms: 3000}

cloud:
  # One GPU; a K-step rollout costs 10 ms fixed (transfer to the GPU, policy/world
  # model set-up) plus 2 ms per predicted step. No spread: service time is exact.
  servers: 1
  base_ms: 10.0
  per_step_ms: 2.0

drift:
  # Modest mismatch between the edge's real world and the cloud's model of it, so
  # that the ε-tube verifier has something to catch besides the delay itself.
  actuation_noise_rad_s: 0.005     # sd of noise on each executed joint velocity (~1% of a typical 0.5 rad/s)
  sensor_noise:
    joint_pos_rad: 0.0005          # encoder-level noise
    joint_vel_rad_s: 0.002         # velocity from differentiated encoders is noisier
    object_pos_m: 0.001            # 1 mm: a good camera-based object tracker
  friction_scale: 0.9              # the edge's surfaces are 10% less grippy than modelled
  mass_scale: 1.1                  # the blocks weigh 10% more than modelled

strategies:
  blocking: {}                     # the no-caching reference: one request per tick
  t1sc: {}                         # cache one verified step
  nftc: {k: 10}                    # fixed 10-step chunks, verified
  spo: {k_min: 2, k_max: 10, beta: 1}   # SPO with Adaptive Horizon Scaling, as in the paper
  spo_pipelined: {k_min: 2, k_max: 10, beta: 1}   # ours: SPO plus a prefetch timed by an RTT estimate (docs/strategies.md)

seed: 0
# 10 episodes per strategy (4 strategies → 40 episodes). Every strategy of one
# replicate sees the same scene and the same outage schedule (common random numbers).
replicates: 10

report:
  baselines: [blocking, nftc]
