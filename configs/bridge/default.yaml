# The companion's MAVLink link (mavlink_bridge). Ports and ids as PX4 SITL's API link (udpin 14540, companion 1/191).
url: "udpin:0.0.0.0:14540"      # udpin:/udpout:/tcp:/tcpin:HOST:PORT, or a serial device (/dev/ttyACM0) with baud
baud: 921600                    # serial only
source_system: 1                # the companion is a component of the vehicle's system ...
source_component: 191           # ... MAV_COMP_ID_ONBOARD_COMPUTER
target_system: 0                # 0: lock on to the first autopilot heartbeat heard
target_component: 1             # MAV_COMP_ID_AUTOPILOT1
connect_timeout_s: 30.0         # wait this long for the autopilot's first heartbeat
heartbeat_rate_hz: 1.0          # our own heartbeat (MAVLink heartbeat service: 1 Hz)
heartbeat_timeout_s: 3.0        # autopilot heartbeat silent this long = link lost (MAVSDK's 3 s)
takeoff_altitude_m: 2.5         # default for takeoff() without an altitude (PX4 MIS_TAKEOFF_ALT default)
command:
  timeout_s: 0.5                # per transmission (MAVSDK DEFAULT_TIMEOUT_S)
  retries: 3                    # re-transmissions after the first
  in_progress_timeout_s: 3.0    # an IN_PROGRESS ack extends the wait to this
param:
  timeout_s: 0.5
  retries: 5
setpoint:
  rate_hz: 50.0                 # the stream thread's rate
  offboard_prestream_s: 1.0     # PX4: stream this long before switching to OFFBOARD
  ardupilot_position_resend_hz: 1.0   # GUIDED position targets are one-shot: send on change, re-send this often
  gil_switch_interval_ms: 1.0   # process-wide sys.setswitchinterval: a busy Python thread yields within 1 ms
  limits:
    max_distance_m: 1000.0
    max_speed_mps: 20.0
    max_accel_mps2: 15.0
    max_rate_radps: 6.0
telemetry:
  rates_hz:                     # SET_MESSAGE_INTERVAL requests (Hz)
    HEARTBEAT: 5.0              # mode changes by a pilot or GCS are seen within 0.2 s
    ATTITUDE: 50.0
    ATTITUDE_QUATERNION: 50.0
    LOCAL_POSITION_NED: 50.0
    GLOBAL_POSITION_INT: 10.0
    GPS_RAW_INT: 5.0
    EXTENDED_SYS_STATE: 5.0
    SYS_STATUS: 2.0
    BATTERY_STATUS: 1.0
  px4:
    HIGHRES_IMU: 50.0
    ESTIMATOR_STATUS: 2.0       # estimator flags for readiness (where the autopilot streams it)
  ardupilot:
    SCALED_IMU: 50.0
    EKF_STATUS_REPORT: 2.0      # EKF flags for readiness: real ArduCopter gives a position ~21 s after home
  ardupilot_stream_rate_hz: 10  # REQUEST_DATA_STREAM fallback when SET_MESSAGE_INTERVAL is refused
  home_request_interval_s: 2.0  # REQUEST_MESSAGE(HOME_POSITION) until one arrives
signing:
  key_hex: null                 # 64 hex digits to sign every outgoing frame
  incoming: require             # require | allow_unsigned (wrong signatures are always refused)
  link_id: 0
tlog: null                      # e.g. flight.tlog: every frame in and out, readable by mavlogdump.py
