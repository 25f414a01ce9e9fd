'dbm_feedforward':
  'ros__parameters':
    'models_file': '/work/main/install/arm_supervisor/share/arm_supervisor/config/physics_models.yaml'
    'model': 'linear'
