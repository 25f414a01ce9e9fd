'dbm_feedforward':
  'ros__parameters':
    'models_file': '/work/main/install/arm_dbm_model/share/arm_dbm_model/config/table2.yaml'
    'model': 'sdp'
