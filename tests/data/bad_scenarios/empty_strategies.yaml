# A scenario with nothing to compare.
task: stack_blocks
strategies: {}
