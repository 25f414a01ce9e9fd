# FEM feedforward (arm_fem_model fem_feedforward): eq. (19) on the FE inverse dynamics.
# arm_file '' = arm_description's config/arm.yaml; payload_mass, supply_voltage and
# torque_constant (printed | corrected) default to that file's values when not set here.
fem_feedforward:
  ros__parameters:
    arm_file: ''
