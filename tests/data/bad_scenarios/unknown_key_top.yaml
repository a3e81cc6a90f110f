# A misspelt top-level section must not be ignored.
task: stack_blocks
stratgies:
  spo: {}
