'recorder':
  'ros__parameters':
    'output': '/work/main/bags/paper_move_physics/bag'
    'use_sim_time': true
