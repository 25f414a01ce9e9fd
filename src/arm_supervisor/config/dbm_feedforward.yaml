# DBM feedforward (arm_dbm_model dbm_feedforward): the inverted data-based models.
# models_file '' = Table 2 of the paper (arm_dbm_model config/table2.yaml). The graph passes the
# models file matching the plant: Table 2 for --plant table2, the models identified from the
# physics sim (config/physics_models.yaml of arm_supervisor) for --plant physics.
dbm_feedforward:
  ros__parameters:
    models_file: ''
    model: linear              # linear | sdp
    position_tolerance_deg: 0.05
