# An unclosed flow list.
task: stack_blocks
strategies:
  nftc: {k: [10}
