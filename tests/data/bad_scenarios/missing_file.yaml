# A learned model's checkpoint must exist before any episode runs.
task: stack_blocks
model:
  kind: learned
  checkpoint: checkpoints/no_such_model.pt
