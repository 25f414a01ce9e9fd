'description_publisher':
  'ros__parameters': {}
