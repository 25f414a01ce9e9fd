"""DAQ bridge of the arm: simulated (MuJoCo / Table 2) and real (UE9, NI-DAQmx) backends with safety."""
