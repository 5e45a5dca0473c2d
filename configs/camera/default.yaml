# The companion's and the SITL's camera: 640x480 RGB, 90 deg horizontal field of view -> f = 320 px,
# principal point at the image centre (320, 240), rigidly mounted with its frame coincident with the body frame.
width: 640
height: 480
hfov_deg: 90.0
cx: 320.0
cy: 240.0
rate_hz: 12.5
near_m: 0.5
far_m: 3000.0
