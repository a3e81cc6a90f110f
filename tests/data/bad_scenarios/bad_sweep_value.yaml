# The second value of the sweep is not a valid K_min.
task: stack_blocks
strategies:
  spo: {}
sweep:
  strategies.spo.k_min: [2, 0]
