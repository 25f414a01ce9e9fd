'daq_bridge':
  'ros__parameters':
    'backend': 'sim'
    'plant': 'physics'
    'timing': 'lockstep'
    'discovery_wait': 0.5
    'control': 'servo'
    'feedforward': 'none'
    'rig': 'default'
    'rig_seed': 1
