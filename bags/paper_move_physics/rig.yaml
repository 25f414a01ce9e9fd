# The concrete simulated rig of this run (arm_daq_bridge.rig): the arm as it is.
# Units: SI (kg, m, kg m^2, ohm, N m/A, V s/rad, N m s/rad, N m, N m/rad, s); backlash in deg, dead zone in u.
format: armlab-rig-concrete/1
name: default
seed: 1
spec: default (arm_daq_bridge config/rig_default.yaml)
spec_digest: 18c8b59c0fd35600
joints: [slew, shoulder, elbow, wrist]
deviations: {links.mass_factor.slew: 1.0869948392125717, links.mass_factor.shoulder: 1.084998572169608, links.mass_factor.elbow: 1.1140049338838043,
  links.mass_factor.wrist: 1.1446857328737432, links.com_factor.slew: 1.0, links.com_factor.shoulder: 0.9921303950818547,
  links.com_factor.elbow: 0.9712205703043573, links.com_factor.wrist: 1.1225871813606334, links.inertia_factor.slew: 0.9424397850344963,
  links.inertia_factor.shoulder: 1.0688026528675558, links.inertia_factor.elbow: 1.1086953611951404, links.inertia_factor.wrist: 1.058393594911082,
  payload.mass: 0.5435144269499391, payload.offset: 0.012889739142429909, motors.K_factor.slew: 1.014395905484968,
  motors.K_factor.shoulder: 0.9922250673793863, motors.K_factor.elbow: 1.004489777596972, motors.K_factor.wrist: 1.0188100127949047,
  motors.R_factor.slew: 0.9557508409692818, motors.R_factor.shoulder: 1.053356847913329, motors.R_factor.elbow: 1.0602598945925847,
  motors.R_factor.wrist: 1.035425732802371, transmission.viscous.slew: 0.2658009200993444, transmission.viscous.shoulder: 0.5318121903119444,
  transmission.viscous.elbow: 0.24383867561679373, transmission.viscous.wrist: 0.023720173215762714, transmission.coulomb.slew: 0.5761300338244144,
  transmission.coulomb.shoulder: 0.9138415119139919, transmission.coulomb.elbow: 0.3420619922560624, transmission.coulomb.wrist: 0.081571706630957,
  transmission.backlash_deg.slew: 0.1904227581124421, transmission.backlash_deg.shoulder: 0.13912358100539635, transmission.backlash_deg.elbow: 0.11494566479443713,
  transmission.backlash_deg.wrist: 0.2754247899622735, transmission.stiffness.slew: 2000.5337257165422, transmission.stiffness.shoulder: 3459.918234417601,
  transmission.stiffness.elbow: 376.58845082380543, transmission.stiffness.wrist: 89.89838248900145, transmission.damping.slew: 4.0,
  transmission.damping.shoulder: 8.0, transmission.damping.elbow: 1.518478221160179, transmission.damping.wrist: 0.16616604288897943,
  driver.dead_zone.slew: 0.8477155899060511, driver.dead_zone.shoulder: 1.1122002613436093, driver.dead_zone.elbow: 0.24907327192139003,
  driver.dead_zone.wrist: 0.4624848958505164, driver.tau.slew: 0.15214083146468332, driver.tau.shoulder: 0.004528532509863514,
  driver.tau.elbow: 0.007727466437237123, driver.tau.wrist: 0.047188607133672025, driver.input_delay.slew: 0.0,
  driver.input_delay.shoulder: 2.0, driver.input_delay.elbow: 0.0, driver.input_delay.wrist: 0.0, driver.brake_engage.slew: 0.022520162878376753,
  driver.brake_engage.shoulder: 0.023923795256445182, driver.brake_engage.elbow: 0.02367059821415837, driver.brake_engage.wrist: 0.02665290414876188,
  driver.brake_release.slew: 0.018915018536608045, driver.brake_release.shoulder: 0.015599718584236533, driver.brake_release.elbow: 0.019519032615014063,
  driver.brake_release.wrist: 0.013757525251492294, pot.noise_volts: 0.0017698549850036147, pot.bits: 12.0}
arm:
  links:
    slew:
      mass: 7.391564906645487
      com: 0.0
      inertia: {x: 0.06355719666294139, y: 0.06355719666294139, z: 0.06355719666294139}
    shoulder:
      mass: 1.5949479010893237
      com: 0.08968858771539966
      inertia: {x: 0.010615347948280564, y: 0.023116063776219498, z: 0.012876934361748311}
    elbow:
      mass: 1.4370663647101076
      com: 0.09566522617497919
      inertia: {x: 0.008012984853501758, y: 0.01987558174014528, z: 0.01224664895976152}
    wrist:
      mass: 0.2678564614924559
      com: 0.026380798761974886
      inertia: {x: 0.0003744702378154899, y: 0.0007431298947949181, z: 0.00037928592867233536}
  payload: {mass: 0.5435144269499391, offset: 0.012889739142429909}
  motors:
    slew: {J_m: 3.2999999999999996e-05, B_m: 6.4e-05, R: 2.5805272706170608, K_m: 0.10701876802866413, K_b: 0.10701876802866413,
      r: 50.0}
    shoulder: {J_m: 1.8e-05, B_m: 3.4e-05, R: 4.213427391653316, K_m: 0.05094182718432507, K_b: 0.05094182718432507,
      r: 170.5}
    elbow: {J_m: 1.8e-05, B_m: 3.4e-05, R: 4.241039578370339, K_m: 0.05157150967160614, K_b: 0.05157150967160614,
      r: 139.0}
    wrist: {J_m: 3.2999999999999996e-05, B_m: 6.4e-05, R: 2.795649478566402, K_m: 0.10748445634986244, K_b: 0.10748445634986244,
      r: 21.4}
  torque_constant: corrected
  supply_voltage: 12.0
plant:
  viscous: [0.2658009200993444, 0.5318121903119444, 0.24383867561679373, 0.023720173215762714]
  coulomb: [0.5761300338244144, 0.9138415119139919, 0.3420619922560624, 0.081571706630957]
  backlash_deg: [0.1904227581124421, 0.13912358100539635, 0.11494566479443714, 0.2754247899622735]
  stiffness: [2000.5337257165422, 3459.918234417601, 376.58845082380543, 89.89838248900145]
  damping: [4.0, 8.0, 1.518478221160179, 0.16616604288897943]
  dead_zone: [0.8477155899060511, 1.1122002613436093, 0.24907327192139003, 0.4624848958505164]
  driver_tau: [0.15214083146468332, 0.004528532509863514, 0.007727466437237123, 0.047188607133672025]
  input_delay: [0, 2, 0, 0]
  brake_engage: [0.022520162878376753, 0.023923795256445182, 0.02367059821415837, 0.02665290414876188]
  brake_release: [0.018915018536608045, 0.015599718584236533, 0.019519032615014063, 0.013757525251492294]
  pot_noise_volts: 0.0017698549850036147
  pot_bits: 12
