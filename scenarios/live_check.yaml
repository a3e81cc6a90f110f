# The live-mode validity check (docs/live.md): the paper's network and stack_blocks, run
# once live (`spo-des live --serve-local`: a real server process over loopback, the edge
# paced by the host clock, these links applied in user space) and once in the DES with
# the live server's measured service times. `make live-check` runs both and writes the
# side-by-side table and figure into docs/live.md.
name: live_check
description: >
  stack_blocks at 50 Hz over the paper's WAN (75 ms +- 15 ms each way), blocking, NFTC,
  SPO and pipelined SPO, 5 replicates: live against the DES.
task: stack_blocks

control:
  rate_hz: 50
  max_steps: 600
  time_limit_s: 120    # blocking ends in about 50 s; live runs in real time

network:
  uplink: "delay 75ms 15ms"
  downlink: "delay 75ms 15ms"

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
  blocking: {}
  nftc: {k: 10}
  spo: {k_min: 2, k_max: 10, beta: 1}
  spo_pipelined: {k_min: 2, k_max: 10, beta: 1}

seed: 0
replicates: 5
