# PyBullet back end (gpmpc/sim/pybullet_.py): direct joint-torque control, semi-implicit Euler physics, viscous
# friction -F_v*qd applied explicitly per physics step (thesis §6.2 and §6.4). The robot-specific inputs (URDF path,
# F_v, gravity, fixed/free base) are not set here: they come from the robot's true_model (conf/robot/).
name: pybullet
dt: 0.005                 # physics step Delta t [s] (thesis §6.2: 5 ms); must divide control_period
control_period: 0.01      # torque held constant over this period = MPC sampling time t_s [s]; overridden per
                          # experiment: t_s = 10 ms in Table 6.10 (2 sub-steps), 15 ms in Table 6.12 (3 sub-steps)
velocity_noise_std: 2.0e-4  # std of zero-mean Gaussian noise on measured joint velocities [rad/s]; thesis §6.1
                            # states sigma_n = 2e-4 rad/s "for all subsequent simulations in the chapter" (incl. UR10e)
