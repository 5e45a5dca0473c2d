# Planning and path-following control (companion/planning, companion/control; docs/control.md).
# World NED, body FRD, SI units; keys in degrees end in _deg. Gains act on accelerations.
control:
  output: attitude            # attitude: SET_ATTITUDE_TARGET (q + normalised thrust + body-rate feed-forward)
                              # position: SET_POSITION_TARGET_LOCAL_NED (position + velocity + acceleration + yaw)
  hover_thrust: 0.46          # normalised hover thrust (PX4 MPC_THR_HOVER), corrected online when enabled below
  use_hover_thrust_estimate: true
  thrust_min: 0.12            # PX4 MPC_THR_MIN
  thrust_max: 0.9
  tilt_max_deg: 35.0          # below the autopilot's MPC_TILTMAX_AIR (45)
  kp_tnb: [4.0, 6.0, 6.0]     # position error gains on tangent, normal, binormal (1/s^2)
  kv_tnb: [3.5, 4.5, 4.5]     # velocity error gains on tangent, normal, binormal (1/s)
  ki: 0.5                     # integral of the world position error (1/s^3), anti-windup below
  integral_limit_mps2: 1.5
  position_kp_tnb: [0.6, 0.6, 0.6]  # position output: velocity feed-forward correction from the t/n/b error (1/s)
  position_correction_max_mps: 1.0
  rates_ff: true              # body-rate feed-forward from the reference jerk
  rate_ff_max_deg_s: 90.0
  yaw_rate_max_deg_s: 45.0    # PX4 MPC_YAWRAUTO_MAX
  frenet_min_speed_mps: 0.3   # below this reference speed the last tangent/normal/binormal frame is kept

hover_thrust_estimator:       # 1-state Kalman filter on the hover thrust (in the manner of PX4's mc_hover_thrust_estimator)
  initial_std: 0.05
  process_std_per_sqrt_s: 0.003
  accel_std_mps2: 1.0
  gate_sigma: 4.0
  min: 0.1
  max: 0.8
  min_thrust_for_update: 0.15

hover_pid:                    # small deviations from hover (climb stage), NED axes
  kp: [3.0, 3.0, 16.0]        # 1/s^2
  ki: [0.3, 0.3, 1.0]         # 1/s^3
  kd: [3.5, 3.5, 8.0]         # 1/s, on the measured velocity
  integral_limit_mps2: [1.0, 1.0, 2.0]
  integral_band_m: [0.15, 0.15, 0.1]  # integrate only near the setpoint (no overshoot from a wound-up step)
  accel_limit_mps2: [3.0, 3.0, 4.0]

planning:
  v_cruise_mps: 3.0
  v_max_xy_mps: 5.0           # PX4 MPC_XY_VEL_MAX is 12; the mission flies slower
  v_max_up_mps: 3.0           # PX4 MPC_Z_VEL_MAX_UP
  v_max_down_mps: 1.5         # PX4 MPC_Z_VEL_MAX_DN
  a_max_xy_mps2: 5.0          # PX4 MPC_ACC_HOR_MAX
  a_max_up_mps2: 4.0          # PX4 MPC_ACC_UP_MAX
  a_max_down_mps2: 3.0        # PX4 MPC_ACC_DOWN_MAX
  accel_margin: 0.5           # plan to at most half the acceleration limits ("well below")
  speed_margin: 0.9
  samples_per_segment: 5      # velocity-bound samples per segment (acceleration bounds are exact at segment ends)
  xy_directions: 4            # horizontal bounds: octagon inscribed in the circle of the limit
  continuity: 1               # C1 imposed; C2 results wherever no bound is active (docs/control.md)
  min_segment_m: 0.01
  max_timing_iterations: 8
  osqp: {eps_abs: 1.0e-6, eps_rel: 1.0e-6, max_iter: 4000, polish: true}
