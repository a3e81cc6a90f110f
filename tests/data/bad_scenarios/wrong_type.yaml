# control.rate_hz must be a number.
task: stack_blocks
control:
  rate_hz: fast
