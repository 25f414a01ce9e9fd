# DAQ bridge (arm_daq_bridge daq_bridge) as the graph runs it: the simulated arm, lockstep.
# Every other parameter keeps the node's default (docs/DAQ.md of arm_daq_bridge).
daq_bridge:
  ros__parameters:
    backend: sim               # sim | labjack | nidaqmx | composite
    plant: physics             # physics (MuJoCo) | table2 (the paper's identified models)
    timing: lockstep           # lockstep (simulated only: handshake per sample) | realtime
    rate: 25.0                 # Hz (the paper's 25 samples/s)
    seed: 0                    # simulation seed
