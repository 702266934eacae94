# A real UR robot (or URSim) over RTDE with the ur_rtde package (thesis §6.3; gpmpc/sim/ur_rtde_.py). Needs
# `pip install ur-rtde` (not a gpmpc dependency) and the robot in remote control mode. Velocity-commanded: each
# control period the closed loop sends the OCP's qd_1* with speedJ; the UR controller compensates gravity itself,
# so use it with robot.prior_gravity=0, e.g. `gpmpc evaluate experiment=ur10e_lab_joint sim=ur_rtde sim.robot_ip=...`.
name: ur_rtde
robot_ip: null              # IP address of the robot controller or URSim (required)
connect_timeout: 2.0        # [s] TCP reachability check of the RTDE port 30004 before connecting
frequency: 500.0            # RTDE frequency [Hz] (e-series: 500)
control_period: 0.015       # MPC sampling time t_s [s] (Tables 6.14, D.1); the loop sleeps to a deadline per period
speedj_acceleration: 1.5    # joint acceleration speedJ uses to reach each set-point [rad/s^2] (= qdd_max of the lab runs)
speedj_time: 0.0            # speedJ's blocking time [s]; 0 = return at once (the set-point holds until the next one)
movej_speed: 0.3            # reset: moveJ joint speed to q0 [rad/s]
movej_acceleration: 0.5     # reset: moveJ joint acceleration [rad/s^2]
# The stages read these for every back end: dt is unused here (no simulation), the noise is the robot's own.
dt: 0.015
velocity_noise_std: 0.0
