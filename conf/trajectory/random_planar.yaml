# Random held-out references of the planar arm (issue 21, generalisation study): a seeded Lissajous (6.2) or trefoil
# (6.1) closed curve inside the reachable workspace, blended from its own start point (5.18)/(5.23), mapped to joint
# space by the IK (C.2). gpmpc/trajectories/random.py turns (this config, seed) into an ordinary planar curve
# config; the robot starts on the curve at rest (q0 = IK of the curve at t = 0; experiment.q0_deg is not used).
name: random_planar
kind: random           # a random reference family (gpmpc/trajectories/random.py)
family: planar_curve   # planar_curve (this file) | fourier | pose_curve
seed: 0                # reference seed: each seed draws one reference (a study sweeps it, paths.variant=_r<seed>)
safety: 0.8            # the reference keeps this fraction of robot.limits (|q|, |qd|, |qdd|) on the check grid [-]
input_check_dt: 0.05   # also reject draws the simulated plant cannot follow within the input bounds: the acceleration
                       # input u* = FD_prior(q, qd, ID_true(q, qd, qdd_ref)) the computed-torque controllers would need
                       # keeps `safety` x the qdd limits, checked every this many seconds of the check window [s]
                       # (gpmpc/trajectories/random.py; null: q, qd, qdd only, as before issue 21's input check)
check_duration: 20.0   # window [s] of the limit/workspace check (covers experiment.duration + the MPC horizon)
check_dt: 0.01         # step [s] of the dense check grid (qdd by finite differences of the reference qd)
max_attempts: 500      # rejected draws are redrawn from the seed's stream at most this often (then a ConfigError)
# Annulus [r_min, r_max] [m] every point of the curve stays in: the arm reaches 2 m (l = 1 + 1 m,
# conf/robot/planar2.yaml); r_max = 1.8 keeps it off the singular fully stretched arm, r_min = 0.5 off the base.
radius: [0.5, 1.8]
centre_radius: [0.8, 1.4]      # distance of the curve's centre from the base [m], drawn uniformly
centre_angle_deg: [0.0, 150.0]  # direction of the centre from the base [deg] (x axis = 0, gravity along -y)
shapes: [lissajous, trefoil]   # shapes drawn with equal probability
lissajous:                     # (6.2): [a cos(wt + phi), b sin(n wt)] + centre; phi drawn in [0, 2 pi)
  a: [0.1, 0.4]                # x amplitude [m] (thesis 0.4)
  b: [0.1, 0.3]                # y amplitude [m] (thesis 0.2)
  omega: [0.3, 1.0]            # angular frequency w [rad/s] (thesis 1.0)
  n: [0.5, 1.0, 1.5, 2.0]      # frequency ratios to choose from (rational: a closed curve; thesis 1.5)
trefoil:                       # (6.1): a [sin wt + 2 sin 2wt, cos wt - 2 cos 2wt] + centre
  a: [0.06, 0.15]              # amplitude [m] (thesis 0.14)
  omega: [0.1, 0.4]            # angular frequency w [rad/s] (thesis 0.1)
blending:
  kind: exponential    # must be exponential (5.21): zero rate at t = 0, so the reference starts at rest
  duration: 2.0        # T_b [s]: shorter than the thesis' (5-10 s) since the robot starts on the reference
  steepness: 2.0       # alpha of (5.21) (as the thesis experiments here)
