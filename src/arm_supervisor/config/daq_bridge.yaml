# DAQ bridge (arm_daq_bridge daq_bridge) as the graph runs it: the simulated arm, lockstep.
# Every other parameter keeps the node's default (docs/DAQ.md of arm_daq_bridge).
daq_bridge:
  ros__parameters:
    backend: sim               # sim | labjack | nidaqmx | composite
    plant: physics             # physics (MuJoCo) | table2 (the paper's identified models)
    timing: lockstep           # lockstep (simulated only: steps as soon as a sample's values are in) | realtime
    rate: 25.0                 # Hz (the paper's 25 samples/s)
    seed: 0                    # simulation seed
    # what the bridge applies while active: its joint servo (PI in motor coordinates + optional model
    # feedforward), the feedforward alone (open_loop) or /arm/command (direct). Gains tuned on the
    # physics sim (docs/RUNNING.md); order slew, shoulder, elbow, wrist. Settable while inactive.
    control: servo             # servo | open_loop | direct
    feedforward: none          # none | fem | dbm (none: the applied input is model-free)
    kp: [300.0, 300.0, 600.0, 120.0]     # u/rad
    ki: [400.0, 400.0, 1200.0, 200.0]    # u/(rad s)
