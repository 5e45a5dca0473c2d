# ArduPilot Copter personality parameter table. Names, units and defaults follow ArduCopter 4.5 (units as
# ArduPilot stores them: cm, cm/s, ms). The SITL's inner loops are PX4's cascade: their tuning (MPC_*, MC_*, HTE_*,
# IMU_*) is taken from px4.yaml at load time and listed after these (sitl/autopilot/ardupilot.py).
personality: ardupilot
params:
  SYSID_THISMAV: {type: INT32, default: 1, min: 1, max: 255, description: MAVLink system id of this vehicle}
  SYSID_MYGCS: {type: INT32, default: 255, min: 1, max: 255, description: "Ground station system id (GCS failsafe, overrides)"}
  GUID_OPTIONS: {type: INT32, default: 0, min: 0, max: 1023, description: "Guided options bitmask: 8 = SET_ATTITUDE_TARGET thrust is thrust (else climb rate)"}
  GUID_TIMEOUT: {type: REAL32, default: 3.0, min: 0.1, max: 5.0, unit: s, description: Guided velocity/acceleration/attitude target timeout}
  WPNAV_SPEED: {type: REAL32, default: 500.0, min: 20.0, max: 2000.0, unit: cm/s, description: Horizontal speed in auto modes}
  WPNAV_SPEED_UP: {type: REAL32, default: 250.0, min: 10.0, max: 1000.0, unit: cm/s, description: Climb speed in auto modes (and full climb-rate demand)}
  WPNAV_SPEED_DN: {type: REAL32, default: 150.0, min: 10.0, max: 500.0, unit: cm/s, description: Descent speed in auto modes (and full descent-rate demand)}
  WPNAV_RADIUS: {type: REAL32, default: 200.0, min: 5.0, max: 1000.0, unit: cm, description: "Waypoint radius: a mission waypoint with param2 0 is reached within it (3-D distance)"}
  AUTO_OPTIONS: {type: INT32, default: 0, min: 0, max: 255, description: "AUTO options bitmask: 1 = arming allowed in AUTO"}
  WPNAV_ACCEL: {type: REAL32, default: 250.0, min: 50.0, max: 500.0, unit: cm/s^2, description: Horizontal acceleration in auto modes}
  PILOT_TKOFF_ALT: {type: REAL32, default: 0.0, min: 0.0, max: 1000.0, unit: cm, description: Pilot takeoff altitude (unused without RC)}
  LAND_SPEED: {type: REAL32, default: 50.0, min: 30.0, max: 200.0, unit: cm/s, description: Final descent speed}
  LAND_SPEED_HIGH: {type: REAL32, default: 0.0, min: 0.0, max: 500.0, unit: cm/s, description: Descent speed above LAND_ALT_LOW (0 = WPNAV_SPEED_DN)}
  LAND_ALT_LOW: {type: REAL32, default: 1000.0, min: 100.0, max: 10000.0, unit: cm, description: Altitude where the final descent starts}
  RTL_ALT: {type: REAL32, default: 1500.0, min: 200.0, max: 300000.0, unit: cm, description: RTL altitude (0 = current)}
  RTL_ALT_FINAL: {type: REAL32, default: 0.0, min: 0.0, max: 1000.0, unit: cm, description: Final RTL altitude (0 = land)}
  RTL_LOIT_TIME: {type: REAL32, default: 5000.0, min: 0.0, max: 60000.0, unit: ms, description: Loiter time above home before descending}
  DISARM_DELAY: {type: INT32, default: 10, min: 0, max: 127, unit: s, description: Auto-disarm delay when landed (0 off)}
  ARMING_CHECK: {type: INT32, default: 1, min: 0, max: 1048575, description: "Arming checks bitmask (0 = none, 1 = all)"}
  MOT_THST_HOVER: {type: REAL32, default: 0.46, min: 0.125, max: 0.6875, description: Hover thrust (normalised collective)}
  ANGLE_MAX: {type: REAL32, default: 3000.0, min: 1000.0, max: 8000.0, unit: cdeg, description: Maximum lean angle}
  FENCE_ENABLE: {type: INT32, default: 0, min: 0, max: 1, description: Geofence enable}
  FENCE_TYPE: {type: INT32, default: 7, min: 0, max: 15, description: "Fence types enabled: 1 max altitude, 2 circle (FENCE_RADIUS about home), 4 uploaded polygons and circles (8 min altitude: not simulated)"}
  FENCE_OPTIONS: {type: INT32, default: 0, min: 0, max: 7, description: "Fence options: 2 = inside any inclusion area (union) instead of inside all of them"}
  FENCE_ACTION: {type: INT32, default: 1, min: 0, max: 5, description: "Fence action: 0 report, 1 RTL or land, 2 land, 3 SmartRTL or RTL or land, 4 brake or land, 5 SmartRTL or land"}
  FENCE_RADIUS: {type: REAL32, default: 300.0, min: 30.0, max: 10000.0, unit: m, description: Circular fence radius}
  FENCE_ALT_MAX: {type: REAL32, default: 100.0, min: 10.0, max: 1000.0, unit: m, description: Fence maximum altitude}
  FS_GCS_ENABLE: {type: INT32, default: 0, min: 0, max: 7, description: GCS failsafe (0 disabled)}
