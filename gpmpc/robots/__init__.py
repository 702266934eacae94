"""Robot models: kinematics, dynamics, parameters and limits."""
