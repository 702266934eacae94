# 3-D trefoil knot end-effector pose reference, thesis §6.2.2, eq. (6.6):
#   r^p(t) = a [sin wt + 2 sin 2wt, cos wt - 2 cos 2wt, -3 sin 3wt] + centre,  fixed orientation r^Θ.
# Built by gpmpc.trajectories.pose.PoseReference.from_config.
name: trefoil3d
kind: trefoil3d        # trajectory family: trefoil3d (this file) | fourier (conf/trajectory/ur10e_fourier.yaml)
a: 0.1                 # amplitude a [m] (§6.2.2)
omega: 0.25            # angular frequency w [rad/s] (§6.2.2)
centre: [0.2, 0.7, 1.3]  # shift x_bar [m] in the robot base frame (§6.2.2)
# Fixed orientation r^Θ = [roll phi, pitch theta, yaw psi] [deg], ZYX Euler angles (§2.1.3, A.1), Table 6.12.
orientation_euler_zyx_deg: [180, 0, 0]
# Blending from the initial end-effector pose: position (5.18)/(5.23), quaternion SLERP (5.24) (§6.2.2).
blending:
  kind: exponential    # beta(s) shape: exponential (5.21)-(5.22) | logistic (5.19)-(5.20); thesis does not say which
  duration: 10.0       # blending time T_b [s], Table 6.12
  steepness: 2.0       # alpha of (5.21) [-] (k of (5.19) if kind: logistic); not given in the thesis (our choice)
