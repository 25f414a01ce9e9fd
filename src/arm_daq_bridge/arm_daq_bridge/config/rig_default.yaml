# The default simulated rig: how the lab arm differs from its drawing (arm_description arm.yaml).
# The physics plant runs the arm drawn from this spec with a seed (daq_bridge parameters rig, rig_seed;
# graph/identify --rig, --rig-seed; default seed 1); the FE model keeps arm.yaml. Each value is
# either fixed (a number) or a range [lo, hi] drawn uniformly with the seed. A key left out keeps its
# nominal value (the arm as drawn, the tuned plant of docs/DAQ.md); an unknown key is an error.
# A per-joint key is a mapping {slew, shoulder, elbow, wrist} or one value for all four joints.
# Why each deviation and each bound: docs/DAQ.md, section "The simulated rig".
format: armlab-rig/1
name: default
description: a lab arm as built - cables and fasteners, a real payload, gearbox and belt losses, backlash, belt stretch, motor spread, lags, noisy pots

links:
  # link mass / nominal (section 6): cables, screws, brackets, belt tensioners add mass
  mass_factor:    {slew: [0.95, 1.10], shoulder: [1.05, 1.15], elbow: [1.05, 1.15], wrist: [1.05, 1.20]}
  # COM distance from the proximal joint / nominal: the added mass is not where the drawing's is
  com_factor:     {slew: 1.0, shoulder: [0.92, 1.08], elbow: [0.92, 1.08], wrist: [0.90, 1.15]}
  # all three principal inertias about the COM / nominal (one factor per link keeps a physical body)
  inertia_factor: {slew: [0.90, 1.15], shoulder: [0.90, 1.20], elbow: [0.90, 1.20], wrist: [0.90, 1.20]}

payload:
  mass: [0.50, 0.56]       # kg: the 0.5 kg of section 6 plus its fixture, screws and cable
  offset: [0.0, 0.015]     # m along the wrist beyond a4: the payload's COM is not at the tool point

motors:
  # one unit of a motor type against the data sheet (Table 1): K_m = K_b (same magnet and winding)
  K_factor: [0.96, 1.04]
  # armature resistance: +-5 % tolerance plus a warm winding (copper +0.39 %/K)
  R_factor: [0.95, 1.08]

transmission:
  # viscous friction of the gearbox (and belt) beyond the motor's B_m, N m s/rad at the joint
  viscous:      {slew: [0.2, 0.4], shoulder: [0.3, 0.6], elbow: [0.2, 0.4], wrist: [0.02, 0.05]}
  # Coulomb friction of the gearbox (and belt), N m at the joint (nominal 0.2, 0.3, 0.02, 0.02)
  coulomb:      {slew: [0.4, 0.7], shoulder: [0.6, 1.0], elbow: [0.3, 0.5], wrist: [0.05, 0.10]}
  # backlash: total dead band between the motor and the link, degrees at the joint
  backlash_deg: {slew: [0.15, 0.30], shoulder: [0.10, 0.25], elbow: [0.10, 0.20], wrist: [0.20, 0.40]}
  # torsional stiffness between motor and link, N m/rad at the joint (null: rigid): gearbox output
  # for slew and shoulder, the long belts from the base for elbow and wrist
  stiffness:    {slew: [2000, 3000], shoulder: [2500, 3500], elbow: [300, 450], wrist: [60, 90]}
  # damping across that spring, N m s/rad (about 15 % of critical)
  damping:      {slew: 4.0, shoulder: 8.0, elbow: [1.2, 2.0], wrist: [0.15, 0.25]}

driver:
  # dead zone of the driver's input, u (nominal 1, 1, 0.3, 0.5); the brake engages inside it
  dead_zone:    {slew: [0.8, 1.5], shoulder: [0.8, 1.5], elbow: [0.2, 0.5], wrist: [0.3, 0.8]}
  # first-order output lag of the driver, s (nominal 0.15, 0, 0, 0.05: tuned to Table 2)
  tau:          {slew: [0.13, 0.17], shoulder: [0.003, 0.008], elbow: [0.003, 0.008], wrist: [0.045, 0.055]}
  # input delay, whole samples (fixed: Table 2's shoulder has u_{k-4})
  input_delay:  {slew: 0, shoulder: 2, elbow: 0, wrist: 0}
  # time from a zero driver output until the brake holds, s
  brake_engage: [0.02, 0.04]
  # time from a non-zero driver output until the brake lets go, s
  brake_release: [0.01, 0.02]

pot:
  noise_volts: [0.0010, 0.0020]   # wiper noise sigma, V (nominal 0.0007): long unshielded leads
  bits: 12                        # ADC resolution (both boards: 12 bits over 0..5 V)
