# A misspelt cloud field lists every field the section knows.
task: stack_blocks
cloud:
  base_msec: 12
