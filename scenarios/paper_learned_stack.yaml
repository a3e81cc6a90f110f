# paper_learned's design on stack_blocks (the paper runs it on InsertOntoSquarePeg only).
# The SPO paper's second experiment: the oracle replaced by learned models of modest
# accuracy (a policy and a world model, each a 3-layer MLP with 512 hidden units,
# trained on expert demonstrations of stack_blocks), the same network as
# paper_oracle. The paper reports idle time more than 60% below blocking and about
# 60% fewer discarded predictions than NFTC. Field reference: docs/scenarios.md;
# the models: docs/learned_models.md.
name: paper_learned_stack
description: >
  Learned MLP policy and world model on stack_blocks, 50 Hz control, RTT
  150 ms +- 30 ms (netem 75 ms +- 15 ms each way), K_min 2, K_max 10, beta 1, the
  the paper's epsilon 20 with W calibrated on the training data (state variance);
  blocking, T1SC, NFTC, SPO and pipelined SPO, 10 replicates each. The checkpoint is
  trained on first use (DAgger policy, unrolled world model, chunk rounds; 16-17 CPU-minutes).
task: stack_blocks

control:
  rate_hz: 50          # Δt = 20 ms, the paper's control rate; the models are trained at it
  max_steps: 600       # the paper's step cap per episode
  # Every held tick is stepped. Sleeping rests (the default) are neutral for the oracle, but
  # a learned policy's closed loop amplifies the 1e-11 rad a stepped rest still moves:
  # paper_learned slept against stepped, paired, moved 4 of 25 metrics beyond 0
  # (blocking +0.25 s, t1sc +5.3 s) and flipped two nftc episodes (docs/learned_models.md).
  quiescence: {skip_holds: false}

network:
  # As paper_oracle: `tc netem delay 75ms 15ms` on each direction, netem's uniform
  # jitter, so each one-way delay is uniform in 60-90 ms and the RTT is 150 ms ± 30 ms.
  uplink: "delay 75ms 15ms"
  downlink: "delay 75ms 15ms"

model:
  kind: learned
  # Resolved against this file's folder: <repo>/checkpoints/stack_blocks.
  # Built on demand, not committed (two 2.2 MB weight files plus the data they came
  # from, and tied to the torch and PyBullet versions that made them).
  checkpoint: ../checkpoints/stack_blocks
  train:
    episodes: 60       # noisy expert demonstrations (DART), ~18k transitions
    seed: 0            # collection, DAgger scenes, split, initial weights, batch order
    max_epochs: 40     # early stopping (patience 6) usually ends both models sooner
    betas: [0.5, 0.2, 0.0, 0.0]   # DAgger: the expert's per-tick share in each round
    round_episodes: 20             # learner-driven episodes per round
    chunk_rounds: 2                # then the policy on the world model's predicted chunk states
    unrolled: true                 # world model fine-tuned on the 10-step tube loss
    policy_head: cartesian   # the MLP outputs the gripper's twist; the expert's DLS layer maps it to joints
    policy_view: egocentric  # offsets, heights, tilts, fingers: no absolute x, y, yaw or joints
    evaluation_episodes: 20        # the model card's closed-loop scenes

edge:
  # The paper's reading: W the inverse state variance of the training data (with the
  # task's floors), ε = 20. A root-sum of z-scores of 20 lets a chunk through whose
  # cube is off by many centimetres: this is the tube the paper's claim is made
  # under, not the one a stack needs. The tighter reading
  # (docs/learned_models.md) is `--set edge.epsilon_base=...` on the same file.
  # W itself comes from the checkpoint's calibration.json, not from oracle episodes.
  # The residual tube is `--set edge.calibration.kind=residual --set
  # edge.epsilon_base=auto`.
  epsilon_base: 20
  verify_alignment: pre
  # After two refuted rests in a row the next chunk starts where the robot rests
  # (design.md §3.11). Under ε = 20 no chunk misses here, so it changes nothing.
  rest_anchor_after: 2

strategies:
  blocking: {}
  t1sc: {}
  nftc: {k: 10}        # the paper's fixed-horizon baseline, K = 10 = K_max
  spo: {k_min: 2, k_max: 10, beta: 1}   # the paper's AHS settings
  spo_pipelined: {k_min: 2, k_max: 10, beta: 1}

seed: 0
replicates: 10         # the paper's count; 50 episodes
