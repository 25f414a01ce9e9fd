'move':
  'ros__parameters':
    'summary_file': '/work/main/bags/paper_move_table2/summary.json'
    'wait_for_recorder': true
    'models':
    - 'fem'
    - 'dbm'
    'wait_timeout': 60.0
    'lookahead': 60.0
    'use_sim_time': true
