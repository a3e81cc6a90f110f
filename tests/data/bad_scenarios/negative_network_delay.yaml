# A link's mean delay cannot be negative.
task: stack_blocks
network:
  uplink:
    delay:
      mean_ms: -30
