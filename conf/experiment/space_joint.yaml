# @package _global_
# Free-floating space manipulator (satellite base + 3-DOF anthropomorphic arm), joint-space tracking of the Fourier
# trajectory of Table 6.19 (thesis §6.4, Tables 6.16-6.21). PyBullet with a free base, zero gravity, zero initial
# momenta; mismatch = the joints' viscous friction (Table 6.18), not in the prior. Controllers use the reduced
# dynamics M*(q) qdd + C*(q, qd) qd = tau (5.39): feedback linearisation (5.45) for linear MPC / GP-MPC, forward
# dynamics for NMPC.
defaults:
  - override /robot: space3
  - override /trajectory: space_fourier
  - override /sim: pybullet
  - override /tuning: space_joint
  - override /gp: svgp    # SVGP, M~ = 25 (§6.4.2)

sim:
  control_period: 0.01    # t_s = 10 ms (Table 6.20); PyBullet steps at sim.dt = 5 ms (§6.4)

gp:
  num_inducing: 25        # M~ = 25 (§6.4.2)

experiment:
  name: space_joint
  duration: 50.0          # T = 50 s (§6.4.1): 5000 samples at 10 ms
  collect_duration: null  # `gpmpc collect` runs this long instead (null = duration) [s]
  q0_deg: [0.0, -20.0, 30.0]  # q0 (Table 6.20), also the centre of the Fourier trajectory
  qd0: [0.0, 0.0, 0.0]    # zero initial momenta: arm and base at rest
  gp_source: space_joint
