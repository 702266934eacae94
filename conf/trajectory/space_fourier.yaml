# Space-manipulator joint-space Fourier-series trajectory, thesis §6.4, eq. (6.4) with L = 4, Table 6.19:
#   q(t) = q0 + sum_{l=1}^{L} a_l sin(l w_f t) + b_l cos(l w_f t) - b_l   (so q(0) = q0)
# Built by gpmpc.trajectories.fourier.FourierTrajectory.from_config.
name: space_fourier
kind: fourier
n_harmonics: 4         # L (§6.4)
omega_f: 0.15707963267948966  # w_f = 0.05 pi [rad/s]: the thesis reuses eq. (6.4) of §6.2.1 with its w_f
q0_deg: [0.0, -20.0, 30.0]    # centre q0 [deg], Table 6.20 (a caller-supplied q0 [rad] overrides it)
# Sine coefficients a_l [rad], Table 6.19: one row per joint 1..3, columns l = 1..L.
a:
  - [1.2, 0.2, -0.05, 0.0]
  - [0.6, -0.35, 0.0, -0.1]
  - [0.0, -0.2, 0.15, 0.0]
# Cosine coefficients b_l [rad], Table 6.19.
b:
  - [0.2, -0.09, 0.03, 0.0]
  - [0.25, 0.0, 0.1, 0.0]
  - [-0.5, 0.1, 0.0, 0.1]
blending:
  kind: exponential    # beta(s): exponential (5.21)-(5.22) | logistic (5.19)-(5.20)
  duration: 5.0        # T_b [s], as §6.2.1 (§6.4 does not restate it)
  steepness: 2.0       # alpha of (5.21) (our choice)
