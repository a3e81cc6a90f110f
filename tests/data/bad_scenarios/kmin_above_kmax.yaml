# AHS needs K_min <= K_max.
task: stack_blocks
strategies:
  spo:
    k_min: 12
    k_max: 8
