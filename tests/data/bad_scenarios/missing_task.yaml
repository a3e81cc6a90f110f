# Every scenario names its task.
strategies:
  blocking: {}
