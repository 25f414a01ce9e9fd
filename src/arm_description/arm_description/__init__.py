"""Parameters, URDF, kinematics and trajectory planning of the armlab 4-DOF arm (Sayed et al. 2018)."""
