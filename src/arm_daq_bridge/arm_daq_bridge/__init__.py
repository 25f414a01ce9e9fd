"""DAQ bridge for the arm: simulated (MuJoCo / Table 2) and real (LabJack UE9, NI-DAQmx) backends with safety."""
