# armlab channel map example: slew + shoulder on the LabJack UE9, elbow + wrist on the NI USB-6212.
# Measure the conditioning board's neutral level, volts per unit u and direction on the rig.
format: armlab-channels/1
labjack_ip: 192.168.1.209
labjack_watchdog_timeout: 1   # s (whole, 1..65535): UE9 sets its DACs neutral if the bridge is silent; 0: off
nidaqmx_device: Dev1
supply_channel: {labjack_ue9: 4, nidaqmx: 4}
joints:
  slew:     {device: labjack_ue9, ai: 0, ao: 0, neutral_volts: 2.43, volts_per_u: 0.0243, sign: 1}
  shoulder: {device: labjack_ue9, ai: 1, ao: 1, neutral_volts: 2.43, volts_per_u: 0.0243, sign: 1}
  elbow:    {device: nidaqmx, ai: 0, ao: 0, neutral_volts: 0.0, volts_per_u: 0.1, sign: 1}
  wrist:    {device: nidaqmx, ai: 1, ao: 1, neutral_volts: 0.0, volts_per_u: 0.1, sign: 1}
