# A label that is not a kind names its kind with `strategy:`, which must be known.
task: stack_blocks
strategies:
  spo: {}
  fast:
    strategy: warp_drive
