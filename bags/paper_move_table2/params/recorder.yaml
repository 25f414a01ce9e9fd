'recorder':
  'ros__parameters':
    'output': '/work/main/bags/paper_move_table2/bag'
    'use_sim_time': true
