# Velocity-commanded UR robot, emulated in PyBullet (thesis §6.3; gpmpc/sim/pybullet_velocity.py): the MPC sends
# the predicted next joint velocity qd_1* once per control period; the robot's internal 500 Hz loop tracks it with
#   tau = g_own(q) + M_own(q) (kv e + ki integral(e)),  e = qd_cmd - qd,  |tau| <= robot.tau_max,
# where g_own / M_own come from the true URDF WITHOUT the adapter (the real controller does not know it). PyBullet
# simulates the true URDF WITH the adapter and the explicit viscous friction -F_v qd of the true model.
name: pybullet_velocity
dt: 0.001                 # physics step [s]; must divide loop_period and control_period
control_period: 0.015     # MPC sampling time t_s [s] (Tables 6.14, D.1: 15 ms); need not be a multiple of loop_period
loop_period: 0.002        # internal velocity-loop period [s] (UR RTDE/controller: 500 Hz); a multiple of dt
# Velocity-loop gains (scalar, or one value per joint). With the true inertia equal to M_own every joint obeys
# s^2 + kv s + ki = 0: kv = 300 1/s is a bandwidth of ~300 rad/s (time constant 3.3 ms, 4.5x 1/t_s = 67 rad/s),
# ki = (kv/2)^2 = 22500 1/s^2 makes it critically damped (zeta = 1). kv * loop_period = 0.6 keeps the 2 ms
# sampled loop well inside its stability limit (~2). ki = 0 gives a pure P loop (payload then leaves a steady error).
kv: 300.0                 # [1/s]
ki: 22500.0               # [1/s^2]
velocity_noise_std: 2.0e-4  # std of Gaussian noise on MEASURED joint velocities [rad/s] (§6.1); the loop uses true qd
# Unmodelled tool adapter on the simulated robot only (§6.3); mass 0 = none.
adapter:
  mass: 0.5               # [kg]
  offset: [0.0, 0.0, 0.05]  # centre of mass in the parent_link frame [m]: 5 cm along the tool z axis
  parent_link: tool0      # link it is fixed to (UR10e tool flange frame)
  radius: 0.03            # the adapter's inertia is that of a solid sphere of this radius [m]
  cache_dir: null         # folder of the URDF copy with the adapter (hash-keyed name); null = <system temp>/gpmpc_urdf
