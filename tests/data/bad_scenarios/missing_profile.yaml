# A recorded service profile must exist before any episode runs.
task: stack_blocks
cloud:
  service:
    samples_file: profiles/no_such_profile.parquet
