# paper_learned's design on put_groceries_in_cupboard (the paper runs it on
# InsertOntoSquarePeg only): the oracle replaced by learned models of modest accuracy
# (a policy and a world model, each a 3-layer MLP with 512 hidden units, trained on
# expert demonstrations of the task). Seven pick-and-places an episode, so the step cap
# and the time limit are paper_oracle's for this task. Field reference:
# docs/scenarios.md; the models and this scenario's tables: docs/learned_models.md.
name: paper_learned_groceries
description: >
  Learned MLP policy and world model on put_groceries_in_cupboard, 50 Hz control, RTT
  150 ms +- 30 ms (netem 75 ms +- 15 ms each way), K_min 2, K_max 10, beta 1, the
  paper's epsilon 20 with W calibrated on the training data (state variance);
  blocking, T1SC, NFTC, SPO and pipelined SPO, 10 replicates each, at most 3000
  executed steps. The checkpoint is trained on first use (the task's sizes: 24
  demonstrations, 6 scenes a DAgger round, 20 epochs; about 14 minutes on 2 cores).
task: put_groceries_in_cupboard

control:
  rate_hz: 50          # Δt = 20 ms, the paper's control rate; the models are trained at it
  max_steps: 3000      # paper_oracle's cap for this task (the expert needs ~1,600)
  time_limit_s: 300    # paper_oracle's
  # Every held tick is stepped, as in paper_learned (a learned policy's closed loop
  # amplifies what a stepped rest still moves; docs/learned_models.md).
  quiescence: {skip_holds: false}

network:
  # As paper_oracle: `tc netem delay 75ms 15ms` on each direction, netem's uniform
  # jitter, so each one-way delay is uniform in 60-90 ms and the RTT is 150 ms ± 30 ms.
  uplink: "delay 75ms 15ms"
  downlink: "delay 75ms 15ms"

model:
  kind: learned
  # Resolved against this file's folder: <repo>/checkpoints/put_groceries_in_cupboard,
  # the folder `make train TASK=put_groceries_in_cupboard` writes, with the same sizes
  # (TASK_SIZES in src/spo_des/models/training/pipeline.py): either one trains it.
  checkpoint: ../checkpoints/put_groceries_in_cupboard
  train:
    episodes: 24       # noisy expert demonstrations (DART), seven grasps each, ~41k transitions
    seed: 0
    max_epochs: 20     # every fit's cap (40 for the single-object tasks)
    betas: [0.5, 0.2, 0.0, 0.0]   # DAgger: the expert's per-tick share in each round
    round_episodes: 6              # learner-driven episodes per round
    chunk_rounds: 2                # then the policy on the world model's predicted chunk states
    unrolled: true                 # world model fine-tuned on the 10-step tube loss
    policy_head: cartesian
    policy_view: egocentric
    evaluation_episodes: 20        # the model card's closed-loop scenes

edge:
  # The paper's reading: W the inverse state variance of the training data (with the
  # task's floors), ε = 20. The residual tube is `--set edge.calibration.kind=residual
  # --set edge.epsilon_base=auto` (docs/learned_models.md gives both tables).
  epsilon_base: 20
  verify_alignment: pre
  # After two refuted rests in a row the next chunk starts where the robot rests
  # (design.md §3.11), as in paper_learned.
  rest_anchor_after: 2

strategies:
  blocking: {}
  t1sc: {}
  nftc: {k: 10}        # the paper's fixed-horizon baseline, K = 10 = K_max
  spo: {k_min: 2, k_max: 10, beta: 1}   # the paper's AHS settings
  spo_pipelined: {k_min: 2, k_max: 10, beta: 1}

seed: 0
replicates: 10         # the paper's count; 50 episodes
