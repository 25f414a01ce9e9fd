# Joint servo (arm_supervisor servo): per-joint PI in motor coordinates + optional model feedforward.
# u = clip(ff + kp e + ki sum(e dt), -100, 100), e = T (reference - measured) (rad), anti-windup at +-100.
# Gains tuned on the physics sim (docs/RUNNING.md); order: slew, shoulder, elbow, wrist.
servo:
  ros__parameters:
    feedforward: none          # none | fem | dbm (none: the applied input is model-free)
    kp: [300.0, 300.0, 600.0, 120.0]     # u/rad
    ki: [400.0, 400.0, 1200.0, 200.0]    # u/(rad s)
    sample_time: 0.04          # s
    u_limit: 100.0
    joint_state_timeout: 1.0   # s without /joint_states -> stop commanding, reset integrators (> move pace_timeout)
    reset_gap: 1.0             # s between samples that starts a new run (integrators reset)
