# ERK4 integration (eq. 3.9) of the true analytic model (thesis §6.1).
name: erk4
dt: 0.001                 # integrator step [s]
control_period: 0.01      # torque held constant over this period; equals the MPC sampling time t_s [s]
velocity_noise_std: 2.0e-4  # std of zero-mean Gaussian noise on measured joint velocities [rad/s]
