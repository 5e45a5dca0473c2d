# Sensor noise of a typical small-drone autopilot (order of PX4 SITL's figures), and the estimator tuned for it.
imu:                       # sampled at every simulation step
  accel_noise_mps2: 0.03
  accel_bias_mps2: [0.02, -0.02, 0.03]
  gyro_noise_radps: 0.003
  gyro_bias_radps: [0.001, -0.001, 0.0005]
gps:
  rate_hz: 10.0
  pos_noise_h_m: 0.15
  pos_noise_v_m: 0.25
  vel_noise_mps: 0.04
  eph_m: 0.5
  epv_m: 0.8
  satellites: 16
  fix_type: 3
baro:
  rate_hz: 50.0
  alt_noise_m: 0.08
  alt_bias_m: 0.0
mag:                       # field about Zurich (declination 3 deg E, inclination 63 deg down, 0.48 G)
  enabled: true
  rate_hz: 50.0
  declination_deg: 3.0
  inclination_deg: 63.0
  strength_gauss: 0.48
  noise_gauss: 0.003
  bias_gauss: [0.0, 0.0, 0.0]
estimator:
  att_window_s: 1.0
  att_gain: 0.2
  gyro_bias_gain: 0.01
  mag_gain_per_s: 0.3
  mag_bias_gain_per_s2: 0.02
  gps_pos_gain: 0.05
  gps_vel_gain: 0.1
  baro_gain: 0.05
  accel_bias_gain: 0.01      # ~10 s time constant; without it a 0.03 m/s^2 bias held vz 0.027 m/s off
