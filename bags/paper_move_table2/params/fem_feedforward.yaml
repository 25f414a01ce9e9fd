'fem_feedforward':
  'ros__parameters': {}
