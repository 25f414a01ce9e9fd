# Move supervisor (arm_supervisor move): the paper's move of section 6 by default.
# Positions in m (world frame, Y up), pitch = theta2+theta3+theta4 in degrees.
move:
  ros__parameters:
    start_xyz: [0.3, 0.02, 0.0]
    start_pitch_deg: -87.5
    goal_xyz: [0.0, 0.73, 0.35]
    goal_pitch_deg: -4.0
    duration: 3.2              # s (81 samples at 25 Hz)
    time_law: quintic          # cubic | quintic | septic
    elbow: up                  # up | down
    space: joint               # joint | task (straight line)
    trajectory_file: ''        # a planned-trajectory CSV instead of the poses
    from_current: false        # plan from the measured pose instead of start_xyz/start_pitch_deg
    speed_margin: 0.9          # max fraction of a motor's no-load speed at full input
    hold_start: 0.4            # s
    hold_goal: 2.0             # s
    wait_timeout: 30.0         # s to wait for the graph
    joint_state_timeout: 1.0   # s without /joint_states during the run -> failure
    service_timeout: 5.0       # s
    start_tolerance_deg: 2.0   # the arm must be this close to the planned start
    goal_tolerance_mm: 5.0
    goal_tolerance_deg: 0.5
    models: [fem, dbm]         # model nodes to wait for
    wait_for_recorder: false   # also wait for the recorder's subscription of /arm/reference
    lookahead: 0.5             # s: each reference is streamed this long before its sample (graph: 60 in lockstep)
    summary_file: ''           # write the summary as JSON here
    arm_file: ''               # default: arm_description's config/arm.yaml
