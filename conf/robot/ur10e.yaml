# UR10e 6-DOF arm (thesis §6.2; Tables 6.6-6.8, 6.10). Built by gpmpc.robots.ur10e.UR10eArm.from_config.
name: ur10e
# URDFs, relative to the repository root (generated once by tools/write_ur10e_urdf.py; see data/robots/README.md).
urdf_true: data/robots/ur10e.urdf          # true model, simulated: wrist_3_link 0.202 kg (Table 6.8 "true")
urdf_prior: data/robots/ur10e_prior.urdf   # prior model, controllers: wrist_3_link 0.4 kg, I 3e-4/3e-4/4e-4 (Table 6.8)
tool_frame: tool0                          # frame whose pose/Jacobian the kinematics return (= DH frame 6)
# Viscous friction F_v [N m s/rad] per joint (§6.2), in the TRUE model only; the prior model has none.
viscous_friction: [8.0, 6.0, 0.5, 0.005, 0.01, 0.0]
gravity: 9.81                              # [m/s^2] along -z of base_link, both models; 0 disables gravity
# Gravity of the PRIOR model only [m/s^2]; null = same as gravity. The lab experiments (§6.3, ur10e_lab_*) set 0:
# the UR controller compensates gravity itself, so the MPC prior is gravity-free (the true model keeps `gravity`).
prior_gravity: null
# CasADi functions only: zero constant placement/inertia entries below this magnitude (0 = exact). 1e-9 removes
# the ~1e-10 residues of the URDF's rpy=1.570796327 and shrinks the ABA from ~2500 to ~1700 SX instructions at a
# ~1e-9 relative change; the numpy (Pinocchio) path is always exact.
sx_prune_tol: 0.0
# Symmetric joint limits |q| <= q_max [rad], |qd| <= qd_max [rad/s], |qdd| <= qdd_max [rad/s^2].
limits:
  q_max: [6.283185307179586, 6.283185307179586, 6.283185307179586,
          6.283185307179586, 6.283185307179586, 6.283185307179586]    # 360 deg (Table 6.7; 2 pi in Table 6.10)
  # 120, 120, 180, 180, 180, 180 deg/s (Table 6.7). Table 6.10's MPC runs used 1.0 rad/s: override
  # robot.limits.qd_max in the experiment file to reproduce them.
  qd_max: [2.0943951023931953, 2.0943951023931953, 3.141592653589793,
           3.141592653589793, 3.141592653589793, 3.141592653589793]
  qdd_max: [10.0, 10.0, 10.0, 10.0, 10.0, 10.0]                        # Table 6.10
# Symmetric torque bounds |tau| <= tau_max [N m] (Table 6.7), used by the NMPC torque constraints (§6.2.1).
tau_max: [330.0, 330.0, 150.0, 56.0, 56.0, 56.0]
# Placement of the robot base in the world frame of the task-space references (trajectory=trefoil3d). The thesis
# does not state it. We use the UR controller's "Base" frame orientation (base_link rotated by 180 deg about z, the
# frame UR reports poses in) mounted 1.0 m above the world origin: then at q0 of Table 6.12 the tool points down
# (Euler ZYX [180, -20, -10] deg, close to r^Theta = [180, 0, 0]) and the trefoil of eq. 6.6 (centre [0.2, 0.7, 1.3])
# starts 0.27 m away, which the 10 s blending covers. PyBullet simulates in base_link; only poses are mapped.
base_in_world:
  position: [0.0, 0.0, 1.0]   # [m]
  rpy_deg: [0.0, 0.0, 180.0]  # Euler ZYX [roll, pitch, yaw] [deg]
