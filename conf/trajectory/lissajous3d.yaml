# Spatial Lissajous curve in the inertial frame, thesis Appendix D.2, eq. (D.1) (space manipulator, position only):
#   r^p(t) = a [sin wt, sin(n wt + phi), sin(m wt + psi)] + centre.
# Built by gpmpc.trajectories.pose.PoseReference.from_config.
name: lissajous3d
kind: lissajous3d      # trajectory family: lissajous3d (this file) | trefoil3d | fourier
a: 0.1                 # amplitude a [m] (D.1)
omega: 0.1             # angular frequency w [rad/s] (D.1)
n: 1.0                 # frequency ratio of the 2nd coordinate (D.1)
m: 0.5                 # frequency ratio of the 3rd coordinate (D.1)
phi: 1.5707963267948966  # phase of the 2nd coordinate [rad] (pi/2)
psi: 3.141592653589793   # phase of the 3rd coordinate [rad] (pi)
# Centre [m] in the inertial frame; the thesis does not give it. null = the initial end-effector position FK(q0)
# (with the base at its initial pose), so the curve lies where the 3-DOF arm can reach it.
centre: null
# Position only (§D.2.1): null holds the initial end-effector orientation; the MPCs weight orientation with 0.
orientation_euler_zyx_deg: null
blending:
  kind: exponential    # beta(s): exponential (5.21)-(5.22) | logistic (5.19)-(5.20)
  duration: 15.0       # T_b [s] (§D.2.1)
  steepness: 2.0       # alpha of (5.21) (our choice, as conf/trajectory/trefoil3d.yaml)
