# PX4 personality parameter table. Names, meanings and defaults follow PX4 (v1.14-v1.16).
# The SITL's controllers and commander read these; MAVLink PARAM_* reads and writes them.
personality: px4
params:
  MIS_TAKEOFF_ALT: {type: REAL32, default: 2.5, min: 0.0, max: 80.0, unit: m, description: Takeoff altitude above home}
  RTL_RETURN_ALT: {type: REAL32, default: 30.0, min: 0.0, max: 150.0, unit: m, description: Return altitude above home}
  RTL_DESCEND_ALT: {type: REAL32, default: 10.0, min: 2.0, max: 100.0, unit: m, description: Altitude to descend to before landing at home}
  RTL_LAND_DELAY: {type: REAL32, default: 0.0, min: -1.0, max: 300.0, unit: s, description: Loiter time at home before landing (-1 stay)}
  COM_OF_LOSS_T: {type: REAL32, default: 1.0, min: 0.0, max: 60.0, unit: s, description: Offboard loss timeout}
  COM_OBL_RC_ACT: {type: INT32, default: 0, min: 0, max: 7, description: "Offboard loss action: 0 Position, 1 Altitude, 2 Stabilized, 3 Return, 4 Land, 5 Hold, 6 Terminate, 7 Disarm"}
  COM_DISARM_LAND: {type: REAL32, default: 2.0, min: -1.0, max: 20.0, unit: s, description: Auto-disarm after landing (-1 off)}
  COM_DISARM_PRFLT: {type: REAL32, default: 10.0, min: -1.0, max: 20.0, unit: s, description: Auto-disarm if not taking off after arming (-1 off)}
  COM_ARM_WO_GPS: {type: INT32, default: 0, min: 0, max: 1, description: Allow arming without GPS}
  COM_RC_IN_MODE: {type: INT32, default: 3, min: 0, max: 4, description: "Manual control input: 0 RC only (the SITL has no RC: sticks ignored), 1 joystick (MAVLink MANUAL_CONTROL) only, 2 RC and joystick with fallback, 3 RC or joystick keep first, 4 stick input disabled"}
  COM_RC_LOSS_T: {type: REAL32, default: 0.5, min: 0.0, max: 35.0, unit: s, description: Manual control (MANUAL_CONTROL) loss timeout}
  COM_RC_OVERRIDE: {type: INT32, default: 1, min: 0, max: 7, description: "Stick override: bit 0 sticks moved take AUTO modes over (POSCTL), bit 1 OFFBOARD too, bit 2 ignore the throttle stick"}
  COM_RC_STICK_OV: {type: REAL32, default: 30.0, min: 5.0, max: 80.0, unit: "%", description: Stick override threshold (deflection from centre)}
  NAV_RCL_ACT: {type: INT32, default: 0, min: 0, max: 6, description: "Manual control loss action in POSCTL / ALTCTL: 0 disabled (warn, hold), 1 Hold, 2 Return, 3 Land, 5 Terminate, 6 Disarm (PX4 default 2; 0 here: no RC in SITL)"}
  NAV_DLL_ACT: {type: INT32, default: 0, min: 0, max: 6, description: "GCS data link loss action: 0 disabled, 1 Hold, 2 Return, 3 Land, 5 Terminate, 6 Disarm"}
  COM_DL_LOSS_T: {type: REAL32, default: 10.0, min: 5.0, max: 300.0, unit: s, description: GCS heartbeat loss timeout (simulator time)}
  MPC_XY_VEL_MAX: {type: REAL32, default: 12.0, min: 0.0, max: 20.0, unit: m/s, description: Maximum horizontal velocity}
  MPC_XY_CRUISE: {type: REAL32, default: 5.0, min: 3.0, max: 20.0, unit: m/s, description: Default horizontal velocity in auto modes}
  MPC_Z_VEL_MAX_UP: {type: REAL32, default: 3.0, min: 0.5, max: 8.0, unit: m/s, description: Maximum ascent velocity}
  MPC_Z_VEL_MAX_DN: {type: REAL32, default: 1.5, min: 0.5, max: 4.0, unit: m/s, description: Maximum descent velocity}
  MPC_TKO_SPEED: {type: REAL32, default: 1.5, min: 1.0, max: 5.0, unit: m/s, description: Takeoff climb rate}
  MPC_LAND_SPEED: {type: REAL32, default: 0.7, min: 0.6, max: 4.0, unit: m/s, description: Landing descent rate}
  MPC_LAND_ALT1: {type: REAL32, default: 10.0, min: 0.0, max: 122.0, unit: m, description: Altitude to start slowing down for landing}
  MPC_LAND_ALT2: {type: REAL32, default: 5.0, min: 0.0, max: 122.0, unit: m, description: Altitude for landing speed}
  MPC_ACC_HOR: {type: REAL32, default: 3.0, min: 2.0, max: 15.0, unit: m/s^2, description: Horizontal acceleration in auto modes}
  MPC_ACC_HOR_MAX: {type: REAL32, default: 5.0, min: 2.0, max: 15.0, unit: m/s^2, description: Maximum horizontal acceleration}
  MPC_ACC_UP_MAX: {type: REAL32, default: 4.0, min: 2.0, max: 15.0, unit: m/s^2, description: Maximum upward acceleration}
  MPC_ACC_DOWN_MAX: {type: REAL32, default: 3.0, min: 2.0, max: 15.0, unit: m/s^2, description: Maximum downward acceleration}
  MPC_TILTMAX_AIR: {type: REAL32, default: 45.0, min: 20.0, max: 89.0, unit: deg, description: Maximum tilt in air}
  MPC_TILTMAX_LND: {type: REAL32, default: 12.0, min: 10.0, max: 89.0, unit: deg, description: Maximum tilt during landing}
  MPC_THR_HOVER: {type: REAL32, default: 0.46, min: 0.1, max: 0.8, description: Hover thrust (normalised collective)}
  MPC_USE_HTE: {type: INT32, default: 1, min: 0, max: 1, description: Use the hover thrust estimate}
  MPC_THR_MIN: {type: REAL32, default: 0.12, min: 0.05, max: 1.0, description: Minimum collective thrust in flight}
  MPC_THR_MAX: {type: REAL32, default: 1.0, min: 0.0, max: 1.0, description: Maximum collective thrust}
  MPC_XY_P: {type: REAL32, default: 0.95, min: 0.0, max: 2.0, description: Horizontal position gain}
  MPC_Z_P: {type: REAL32, default: 1.0, min: 0.0, max: 1.5, description: Vertical position gain}
  MPC_XY_VEL_P_ACC: {type: REAL32, default: 2.5, min: 1.2, max: 5.0, description: "Horizontal velocity P gain (acceleration per m/s); SITL quad-X airframe tuning: PX4 generic 1.8 overshoots a 5 m offboard step by 12 %, 2.5 by 3 %"}
  MPC_XY_VEL_I_ACC: {type: REAL32, default: 0.4, min: 0.0, max: 60.0, description: Horizontal velocity I gain}
  MPC_XY_VEL_D_ACC: {type: REAL32, default: 0.2, min: 0.0, max: 2.0, description: Horizontal velocity D gain}
  MPC_Z_VEL_P_ACC: {type: REAL32, default: 4.0, min: 2.0, max: 15.0, description: Vertical velocity P gain}
  MPC_Z_VEL_I_ACC: {type: REAL32, default: 2.0, min: 0.2, max: 3.0, description: Vertical velocity I gain}
  MPC_Z_VEL_D_ACC: {type: REAL32, default: 0.0, min: 0.0, max: 2.0, description: Vertical velocity D gain}
  MC_ORBIT_RAD_MAX: {type: REAL32, default: 1000.0, min: 1.0, max: 10000.0, unit: m, description: Maximum radius of orbit}
  MPC_VEL_MANUAL: {type: REAL32, default: 10.0, min: 3.0, max: 20.0, unit: m/s, description: Maximum horizontal velocity from the sticks in POSCTL}
  MPC_MAN_Y_MAX: {type: REAL32, default: 150.0, min: 0.0, max: 400.0, unit: deg/s, description: Maximum yaw rate from the yaw stick}
  MPC_MAN_TILT_MAX: {type: REAL32, default: 35.0, min: 0.0, max: 90.0, unit: deg, description: Maximum tilt from the sticks in ALTCTL}
  MPC_HOLD_DZ: {type: REAL32, default: 0.1, min: 0.0, max: 1.0, description: Stick deadzone (fraction of full deflection)}
  MPC_XY_MAN_EXPO: {type: REAL32, default: 0.6, min: 0.0, max: 1.0, description: Roll / pitch stick expo}
  MPC_Z_MAN_EXPO: {type: REAL32, default: 0.6, min: 0.0, max: 1.0, description: Throttle stick expo}
  MPC_YAW_EXPO: {type: REAL32, default: 0.6, min: 0.0, max: 1.0, description: Yaw stick expo}
  FLW_TGT_HT: {type: REAL32, default: 8.0, min: 8.0, max: 1000.0, unit: m, description: "Follow height: above home (FLW_TGT_ALT_M 0, 1) or above the target (2)"}
  FLW_TGT_DST: {type: REAL32, default: 8.0, min: 1.0, max: 1000.0, unit: m, description: Follow distance from the target}
  FLW_TGT_FA: {type: REAL32, default: 180.0, min: -180.0, max: 180.0, unit: deg, description: "Follow angle, 0 in front of the target's course, clockwise (180 behind)"}
  FLW_TGT_ALT_M: {type: INT32, default: 0, min: 0, max: 2, description: "Follow altitude mode: 0 constant above home, 1 terrain (flat in the SITL: as 0), 2 track the target"}
  FLW_TGT_MAX_VEL: {type: REAL32, default: 5.0, min: 0.0, max: 20.0, unit: m/s, description: "Follow setpoint speed above the target's own (PX4: the follow orbit's tangential speed)"}
  FLW_TGT_RS: {type: REAL32, default: 0.1, min: 0.0, max: 1.0, description: "Follow target estimator responsiveness (stored only: the SITL takes each FOLLOW_TARGET as it comes)"}
  MPC_YAWRAUTO_MAX: {type: REAL32, default: 45.0, min: 0.0, max: 360.0, unit: deg/s, description: Maximum yaw rate in auto modes}
  MC_ROLL_P: {type: REAL32, default: 6.5, min: 0.0, max: 12.0, description: Roll attitude gain}
  MC_PITCH_P: {type: REAL32, default: 6.5, min: 0.0, max: 12.0, description: Pitch attitude gain}
  MC_YAW_P: {type: REAL32, default: 2.8, min: 0.0, max: 5.0, description: Yaw attitude gain}
  MC_ROLLRATE_MAX: {type: REAL32, default: 220.0, min: 0.0, max: 1800.0, unit: deg/s, description: Maximum roll rate}
  MC_PITCHRATE_MAX: {type: REAL32, default: 220.0, min: 0.0, max: 1800.0, unit: deg/s, description: Maximum pitch rate}
  MC_YAWRATE_MAX: {type: REAL32, default: 200.0, min: 0.0, max: 1800.0, unit: deg/s, description: Maximum yaw rate}
  MC_ROLLRATE_P: {type: REAL32, default: 0.15, min: 0.01, max: 0.5, description: Roll rate P gain}
  MC_ROLLRATE_I: {type: REAL32, default: 0.2, min: 0.0, max: 10.0, description: Roll rate I gain}
  MC_ROLLRATE_D: {type: REAL32, default: 0.003, min: 0.0, max: 0.01, description: Roll rate D gain}
  MC_PITCHRATE_P: {type: REAL32, default: 0.15, min: 0.01, max: 0.6, description: Pitch rate P gain}
  MC_PITCHRATE_I: {type: REAL32, default: 0.2, min: 0.0, max: 10.0, description: Pitch rate I gain}
  MC_PITCHRATE_D: {type: REAL32, default: 0.003, min: 0.0, max: 0.01, description: Pitch rate D gain}
  MC_YAWRATE_P: {type: REAL32, default: 0.5, min: 0.0, max: 0.6, description: "Yaw rate P gain; SITL quad-X airframe tuning: with PX4 generic 0.2 a 90 deg yaw step overshoots 33 % and takes 5.8 s, with 0.5 it overshoots 6 % and settles to 2 deg in 1.5 s"}
  MC_YAWRATE_I: {type: REAL32, default: 0.1, min: 0.0, max: 10.0, description: Yaw rate I gain}
  MC_YAWRATE_D: {type: REAL32, default: 0.0, min: 0.0, max: 0.01, description: Yaw rate D gain}
  MPC_THR_XY_MARG: {type: REAL32, default: 0.3, min: 0.0, max: 0.5, description: Horizontal thrust margin kept when vertical thrust is prioritised}
  MPC_VELD_LP: {type: REAL32, default: 5.0, min: 0.0, max: 10.0, unit: Hz, description: Low-pass cutoff of the velocity derivative (D term)}
  HTE_HT_NOISE: {type: REAL32, default: 0.0036, min: 0.0001, max: 1.0, description: Hover thrust estimator process noise}
  HTE_ACC_GATE: {type: REAL32, default: 3.0, min: 1.0, max: 10.0, description: Hover thrust estimator innovation gate (sigma)}
  MC_RR_INT_LIM: {type: REAL32, default: 0.3, min: 0.0, max: 1.0, description: Roll rate integrator limit}
  MC_PR_INT_LIM: {type: REAL32, default: 0.3, min: 0.0, max: 1.0, description: Pitch rate integrator limit}
  MC_YR_INT_LIM: {type: REAL32, default: 0.3, min: 0.0, max: 1.0, description: Yaw rate integrator limit}
  IMU_DGYRO_CUTOFF: {type: REAL32, default: 30.0, min: 0.0, max: 1000.0, unit: Hz, description: Low-pass cutoff of the angular acceleration (rate D term)}
  IMU_INTEG_RATE: {type: INT32, default: 250, min: 100, max: 1000, unit: Hz, description: Attitude loop rate (PX4 publishes the attitude that drives mc_att_control at this rate); the rate loop runs at the IMU rate}
  MPC_LOOP_RATE: {type: INT32, default: 50, min: 25, max: 400, unit: Hz, description: "SITL: position/velocity loop and navigator rate (PX4 runs them on each local-position estimate, ~100 Hz)"}
  GF_ACTION: {type: INT32, default: 2, min: 0, max: 5, description: "Geofence breach action: 0 none, 1 warning, 2 Hold, 3 Return, 4 Terminate, 5 Land"}
  GF_MAX_HOR_DIST: {type: REAL32, default: 0.0, min: 0.0, max: 10000.0, unit: m, description: Maximum horizontal distance from home (0 off)}
  GF_MAX_VER_DIST: {type: REAL32, default: 0.0, min: 0.0, max: 10000.0, unit: m, description: Maximum altitude above home (0 off)}
  LNDMC_Z_VEL_MAX: {type: REAL32, default: 0.25, min: 0.0, max: 2.0, unit: m/s, description: Land detector vertical speed limit}
  LNDMC_XY_VEL_MAX: {type: REAL32, default: 1.5, min: 0.0, max: 5.0, unit: m/s, description: Land detector horizontal speed limit}
  LNDMC_TRIG_TIME: {type: REAL32, default: 1.0, min: 0.1, max: 10.0, unit: s, description: Land detector trigger time}
  MAV_SYS_ID: {type: INT32, default: 1, min: 1, max: 250, description: MAVLink system id}
  MAV_COMP_ID: {type: INT32, default: 1, min: 1, max: 250, description: MAVLink component id}
  MAV_FWDEXTSP: {type: INT32, default: 1, min: 0, max: 1, description: Forward external setpoint messages}
  SYS_AUTOSTART: {type: INT32, default: 4001, min: 0, max: 9999999, description: Airframe (4001 generic quadcopter)}
