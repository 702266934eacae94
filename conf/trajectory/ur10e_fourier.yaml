# UR10e joint-space Fourier-series trajectory, thesis §6.2.1, eqs. (6.4)-(6.5):
#   q(t) = q0 + sum_{l=1}^{L} a_l sin(l w_f t) + b_l cos(l w_f t) - b_l   (so q(0) = q0)
# Built by gpmpc.trajectories.fourier.FourierTrajectory.from_config.
name: ur10e_fourier
kind: fourier          # trajectory family: fourier (this file) | trefoil3d (conf/trajectory/trefoil3d.yaml)
n_harmonics: 5         # L, number of harmonics [-] (§6.2.1); must equal the row length of a and b
omega_f: 0.15707963267948966  # fundamental angular frequency w_f = 0.05 pi [rad/s] (§6.2.1)
# Centre q0 of (6.4) = robot initial joint configuration [deg], Table 6.10 (a caller-supplied q0 [rad] overrides it).
q0_deg: [100, -150, -50, -70, -70, 90]
# Sine coefficients a_l [rad], Table 6.9: one row per joint 1..6, columns l = 1..L.
a:
  - [0.8, -0.25, 0.2, -0.06, 0.1]
  - [-0.3, 0.24, -0.02, 0.08, -0.05]
  - [-0.6, -0.45, 0.0, -0.1, 0.03]
  - [0.4, -0.09, -0.07, 0.0, -0.05]
  - [0.31, -0.03, 0.12, -0.01, -0.07]
  - [0.3, -0.2, 0.023, -0.02, 0.08]
# Cosine coefficients b_l [rad], Table 6.9: one row per joint 1..6, columns l = 1..L.
b:
  - [-0.6, 0.3, 0.1, 0.02, 0.04]
  - [-0.4, -0.1, 0.04, 0.12, 0.0]
  - [0.2, 0.0, 0.04, -0.05, 0.09]
  - [0.3, -0.03, 0.014, 0.2, 0.03]
  - [0.36, -0.1, -0.06, -0.14, 0.0]
  - [0.2, -0.2, 0.0, 0.16, 0.0]
# Joint blending from rest at q0: q by (5.18), qd by (5.23) (§6.2.1). Set `blending: null` for the raw series.
blending:
  kind: exponential    # beta(s) shape: exponential (5.21)-(5.22, zero initial rate) | logistic (5.19)-(5.20); thesis does not say which
  duration: 5.0        # blending time T_b [s] (§6.2.1)
  steepness: 2.0       # alpha of (5.21) [-] (k of (5.19) if kind: logistic); not given in the thesis (our choice)
