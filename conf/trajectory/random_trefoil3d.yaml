# Random held-out task-space references of the UR10e (issue 21, generalisation study): a seeded 3-D trefoil (6.6) or
# spatial Lissajous curve (D.1) with random size, speed, phases and centre and the fixed orientation of §6.2.2,
# blended (5.18)/(5.23)/(5.24). gpmpc/trajectories/random_pose.py returns an ordinary `kind: trefoil3d` /
# `lissajous3d` config (conf/trajectory/trefoil3d.yaml); the robot starts on the curve at rest (q0 = inverse
# kinematics of the pose at t = 0, started from experiment.q0_deg so the arm keeps its branch).
name: random_trefoil3d
kind: random           # a random reference family (gpmpc/trajectories/random.py)
family: pose_curve     # planar_curve | fourier | pose_curve (this file)
seed: 0                # reference seed: each seed draws one reference (a study sweeps it, paths.variant=_r<seed>)
safety: 0.8            # the IK joint path keeps this fraction of robot.limits (2 pi, 1 rad/s, 10 rad/s^2) [-]
input_check_dt: 0.05   # also reject draws the simulated plant cannot follow within the input bounds: the acceleration
                       # input u* = FD_prior(q, qd, ID_true(q, qd, qdd_ref)) the computed-torque controllers would need
                       # keeps `safety` x the qdd limits, checked every this many seconds of the check window [s]
                       # (gpmpc/trajectories/random.py; null: q, qd, qdd only, as before issue 21's input check)
check_duration: 12.0   # window [s] of the IK/limit check (covers experiment.duration + the MPC horizon)
check_dt: 0.05         # step [s] of the check grid (inverse kinematics at every point, qd, qdd by differences)
max_attempts: 100      # rejected draws are redrawn from the seed's stream at most this often (then a ConfigError)
ik_tol: 1.0e-8         # residual [m, -] the inverse kinematics must reach at every grid point
min_singular_value: 0.02  # smallest singular value of the pose Jacobian on the path: away from singularities
centre: [0.2, 0.7, 1.3]        # nominal centre [m] in the world frame (§6.2.2)
centre_spread: [0.15, 0.15, 0.1]  # centre = nominal + U(-spread, spread) per axis [m]
orientation_euler_zyx_deg: [180, 0, 0]  # fixed tool orientation r^Theta [deg] (Table 6.12)
shapes: [trefoil3d, lissajous3d]  # shapes drawn with equal probability
trefoil3d:             # (6.6): a [sin wt + 2 sin 2wt, cos wt - 2 cos 2wt, -3 sin 3wt] + centre
  a: [0.05, 0.1]       # amplitude [m] (thesis 0.1)
  omega: [0.15, 0.3]   # angular frequency w [rad/s] (thesis 0.25)
lissajous3d:           # (D.1): a [sin wt, sin(n wt + phi), sin(m wt + psi)] + centre; phi, psi drawn in [0, 2 pi)
  a: [0.08, 0.2]       # amplitude [m]
  omega: [0.2, 0.6]    # angular frequency w [rad/s]
  n: [1.0, 2.0]        # frequency ratios of the 2nd coordinate to choose from
  m: [0.5, 1.0, 1.5]   # frequency ratios of the 3rd coordinate to choose from
blending:
  kind: exponential    # must be exponential (5.21): zero rate at t = 0, so the reference starts at rest
  duration: 2.0        # T_b [s] (thesis 10 s; shorter, since the robot starts on the curve)
  steepness: 2.0       # alpha of (5.21) (as conf/trajectory/trefoil3d.yaml)
