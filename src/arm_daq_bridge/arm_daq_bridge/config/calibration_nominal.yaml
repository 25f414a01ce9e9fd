# armlab potentiometer calibration: theta [rad] = gain [rad/V] * v [V] + offset [rad]
format: armlab-calibration/1
joints:
  slew:
    gain: 1.2217304763960308
    offset: -3.054326190990077
    travel:
    - 0.02
    - 4.98
  shoulder:
    gain: 1.2217304763960308
    offset: -3.054326190990077
    travel:
    - 0.02
    - 4.98
  elbow:
    gain: 1.2217304763960308
    offset: -3.054326190990077
    travel:
    - 0.02
    - 4.98
  wrist:
    gain: 1.2217304763960308
    offset: -3.054326190990077
    travel:
    - 0.02
    - 4.98
