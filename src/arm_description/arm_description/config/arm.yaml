# armlab: every number of the arm, from Sayed, Abdelhamid & Shaban (Life Sci J 2018) unless marked.
# Units are SI unless a key says otherwise (J_m_gcm2 is in g*cm^2 exactly as Table 1 prints it).
# World frame: Y up, gravity -Y, table at Y = 0 (docs/DESIGN.md section 4).
format: armlab-arm/1
joint_names: [slew, shoulder, elbow, wrist]
sample_time: 0.04          # s, section 2 (25 samples/s)
gravity: 9.81              # m/s^2, along -Y
geometry:                  # section 6
  d: 0.385                 # shoulder height above the table, m
  a2: 0.2175               # shoulder -> elbow, m
  a3: 0.208                # elbow -> wrist, m
  a4: 0.15                 # wrist -> end effector, m
# DH table of section 3 (after the base rotation about X_o by -90 deg), angles in degrees.
dh:
  base_rotation_x_deg: -90.0
  rows:
    - {joint: slew,     alpha_deg: 90.0, a: 0.0,    d: 0.385}
    - {joint: shoulder, alpha_deg: 0.0,  a: 0.2175, d: 0.0}
    - {joint: elbow,    alpha_deg: 0.0,  a: 0.208,  d: 0.0}
    - {joint: wrist,    alpha_deg: 0.0,  a: 0.15,   d: 0.0}
# Link inertial data, section 6. com = distance of the COM along the link from its proximal joint.
# Inertias are about the COM in the link frame: x along the link, y vertical in the arm plane,
# z the joint axis at theta = 0 (the paper does not say; this reading is consistent with A.3).
# Link 1 (slew column) only matters through I_y; its x/z inertias and COM height are not in the
# paper (marked assumed) and do not enter any joint torque.
links:
  slew:     {mass: 6.8,  com: 0.0,    inertia: {x: 0.067439,   y: 0.067439,  z: 0.067439}, com_height: 0.1925}
  shoulder: {mass: 1.47, com: 0.0904, inertia: {x: 9.932e-3,  y: 2.1628e-2, z: 1.2048e-2}}
  elbow:    {mass: 1.29, com: 0.0985, inertia: {x: 7.2274e-3, y: 1.7927e-2, z: 1.1046e-2}}
  wrist:    {mass: 0.234, com: 0.0235, inertia: {x: 3.5381e-4, y: 7.0213e-4, z: 3.5836e-4}}
payload:
  mass: 0.5                # kg, point mass at the end effector (section 6)
# Joint limits (not in the paper; chosen to cover the rig's workspace and the paper's move).
# Angles are the DH angles theta of eq. (1), in degrees; velocity in deg/s.
limits:
  slew:     {lower_deg: -170.0, upper_deg: 170.0, velocity_deg_s: 120.0}
  shoulder: {lower_deg: -30.0,  upper_deg: 150.0, velocity_deg_s: 60.0}
  elbow:    {lower_deg: -150.0, upper_deg: 150.0, velocity_deg_s: 60.0}
  wrist:    {lower_deg: -120.0, upper_deg: 120.0, velocity_deg_s: 120.0}
# Motors, Table 1 exactly as printed. K_m_printed is the printed torque constant; in SI units
# K_m must equal K_b (docs/DESIGN.md section 4), so `corrected` uses K_m = K_b.
motors:
  torque_constant: corrected   # printed | corrected
  supply_voltage: 12.0         # V_s in V; not stated in the paper (12 V fits Table 2's steady speeds)
  joints:
    slew:     {J_m_gcm2: 330, B_m: 6.4e-5, R: 2.7, K_m_printed: 0.047,  K_b: 0.10550,  r: 50.0}
    shoulder: {J_m_gcm2: 180, B_m: 3.4e-5, R: 4.0, K_m_printed: 0.0029, K_b: 0.051341, r: 170.5}
    elbow:    {J_m_gcm2: 180, B_m: 3.4e-5, R: 4.0, K_m_printed: 0.0029, K_b: 0.051341, r: 139.0}
    wrist:    {J_m_gcm2: 330, B_m: 6.4e-5, R: 2.7, K_m_printed: 0.047,  K_b: 0.10550,  r: 21.4}
