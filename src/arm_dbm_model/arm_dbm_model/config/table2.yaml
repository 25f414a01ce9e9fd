# Table 2 of Sayed et al. (2018): linear TF and nonlinear SDP-TF models of the four joints.
# y_k: joint angle in degrees, u_k: normalized input in [-100, 100], sample time 0.04 s.
# Linear: y_k = -a1 y_{k-1} - ... - an y_{k-n} + b1 u_{k-d} + ... (docs/DESIGN.md section 2).
# SDP (eq. 16): each parameter is c0 + sum_r c_r chi^r in the named state (docs/DBM.md).
# Transcription notes: the paper prints y_k = -(p) y_{k-1}, so a1 = p; the wrist's second term is
# printed "+(1.717e-6 u^2 - 0.7776) y_{k-2}", so a2 = 0.7776 - 1.717e-6 u^2. The nonlinear
# elbow model acts through u_{k-2} (delay 2) while its linear model has delay 1, as printed.
format: armlab-dbm-models/1
# Deviation form: y in the equations is x = y - y_op, y_op the angle where the joint was released
# from rest (the data were deviations about an operating level; docs/DBM.md "Deviation form").
form: deviation
sample_time: 0.04
units: {y: deg, u: normalized}
provenance:
  source: "Sayed, Abdelhamid, Shaban, Life Sci J 2018, Table 2 (as printed)"
  method: "SRIV (CAPTAIN toolbox), PRBS experiments at 25 Hz"
joints:
  slew:
    linear: {structure: [2, 1, 1], a: [-1.808, 0.808], b: [0.0107], rt2: 0.83, method: table}
    sdp:
      structure: [2, 1, 1]
      a:
        - {state: "u[k-1]", powers: [0, 2], coeffs: [-1.81, 2.9e-7]}
        - {state: "u[k-1]", powers: [0, 1], coeffs: [0.81, 1.9e-6]}
      b:
        - {state: "u[k-1]", powers: [0, 2], coeffs: [0.0152, -5.18e-7]}
      rt2: 0.87
      method: table
  shoulder:
    linear: {structure: [1, 1, 4], a: [-0.995], b: [0.0335], rt2: 0.64, method: table}
    sdp:
      structure: [1, 1, 4]
      a:
        - {state: "y[k-1]", powers: [0, 1], coeffs: [-0.97, 3.653e-4]}
      b: [0.0386]
      rt2: 0.82
      method: table
  elbow:
    linear: {structure: [2, 1, 1], a: [-1.6042, 0.6046], b: [0.0209], rt2: 0.81, method: table}
    sdp:
      structure: [2, 1, 2]
      a:
        - {state: "u[k-2]", powers: [0, 1], coeffs: [-1.72, 2.0366e-5]}
        - {state: "y[k-1]", powers: [0, 2], coeffs: [0.73, -9.08e-7]}
      b:
        - {state: "u[k-2]", powers: [0, 2], coeffs: [0.0144, 1.88e-7]}
      rt2: 0.90
      method: table
  wrist:
    linear: {structure: [2, 1, 1], a: [-1.7726, 0.7735], b: [0.0365], rt2: 0.82, method: table}
    sdp:
      structure: [2, 1, 1]
      a:
        - {state: "u[k-1]", powers: [0, 2], coeffs: [-1.775, 1.779e-6]}
        - {state: "u[k-1]", powers: [0, 2], coeffs: [0.7776, -1.717e-6]}
      b:
        - {state: "u[k-1]", powers: [0, 1], coeffs: [0.0485, 7.163e-5]}
      rt2: 0.85
      method: table
