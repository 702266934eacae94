# Random held-out joint references of the space manipulator (issue 21, generalisation study): a seeded Fourier
# series of the form of Table 6.19 (eq. 6.4 with L = 4, conf/trajectory/space_fourier.yaml), joint blending
# (5.18)/(5.23). gpmpc/trajectories/random.py returns an ordinary `kind: fourier` config; the robot starts at q0 at
# rest (zero momenta).
name: random_space_fourier
kind: random           # a random reference family (gpmpc/trajectories/random.py)
family: fourier        # planar_curve | fourier (this file) | pose_curve
seed: 0                # reference seed: each seed draws one reference (a study sweeps it, paths.variant=_r<seed>)
safety: 0.8            # q, qd, qdd keep this fraction of robot.limits (conf/robot/space3.yaml: 1.5 rad/s, 4 rad/s^2)
input_check_dt: 0.05   # also reject draws the simulated plant cannot follow within the input bounds: the acceleration
                       # input u* = FD_prior(q, qd, ID_true(q, qd, qdd_ref)) the computed-torque controllers would need
                       # keeps `safety` x the qdd limits, checked every this many seconds of the check window [s]
                       # (gpmpc/trajectories/random.py; null: q, qd, qdd only, as before issue 21's input check)
check_duration: 40.0   # window [s] of the limit check: one period 2 pi / w_f of the series
check_dt: 0.01         # step [s] of the dense check grid
max_attempts: 200      # rejected draws are redrawn from the seed's stream at most this often (then a ConfigError)
n_harmonics: 4         # L (§6.4, Table 6.19)
omega_f: 0.15707963267948966  # w_f = 0.05 pi [rad/s] (as space_fourier.yaml)
decay: 1.0             # a_l, b_l ~ N(0, l^-decay) before scaling
# Each joint's coefficients are scaled to the largest scale that keeps |q - q0| <= amplitude_max and the limits,
# times an intensity drawn uniformly from this range (then shrunk by 0.9 until the blended reference fits) [-].
# Lower than the UR10e's: the torque bound tau_max = 10 N m (Table 6.18) binds before the rate limit.
intensity: [0.2, 0.6]
amplitude_max: 1.2     # largest excursion |q - q0| of a joint [rad] (Table 6.19's joint 1 reaches ~1.4 rad)
q0_spread_deg: 20.0    # centre q0 = experiment.q0_deg (Table 6.20) + U(-spread, spread) per joint [deg]
blending:
  kind: exponential    # must be exponential (5.21): zero rate at t = 0, so the reference starts at rest
  duration: 2.0        # T_b [s] (thesis 5 s; shorter, since q(0) = q0 and the blend only ramps the rate up)
  steepness: 2.0       # alpha of (5.21)
