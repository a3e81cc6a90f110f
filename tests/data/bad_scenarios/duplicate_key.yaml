# YAML keeps the last of two equal keys silently; a scenario must not.
task: stack_blocks
replicates: 3
seed: 1
replicates: 5
