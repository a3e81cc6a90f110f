# A misspelt nested field must not be ignored.
task: stack_blocks
edge:
  calibration:
    episodes: 3
    sede: 7
