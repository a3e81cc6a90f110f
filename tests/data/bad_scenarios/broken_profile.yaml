# A recorded service profile must be a Parquet profile, checked when the file is loaded.
task: stack_blocks
cloud:
  servers: 2
  service: {samples_file: profiles/not_parquet.parquet}
