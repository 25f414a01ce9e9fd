# Recorder (arm_supervisor recorder): every topic of docs/DESIGN.md section 2 into a rosbag2 (MCAP) directory.
# output '' = runs/<UTC timestamp>/bag; the graph passes <out>/bag.
recorder:
  ros__parameters:
    output: ''
    all: false
    flush_interval: 0.5        # s of messages at most lost on SIGKILL (reindex recovers the rest)
    queue_depth: 1000
