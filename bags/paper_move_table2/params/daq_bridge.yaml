'daq_bridge':
  'ros__parameters':
    'backend': 'sim'
    'plant': 'table2'
    'timing': 'lockstep'
    'discovery_wait': 0.5
    'control': 'servo'
    'feedforward': 'none'
