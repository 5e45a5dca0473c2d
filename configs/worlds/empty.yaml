# A flat field with nothing on it: home only. For flight tests of the vehicle itself.
name: empty
seed: 0
home:
  lat_deg: 47.397742
  lon_deg: 8.545594
  alt_amsl_m: 488.0
  yaw_deg: 0.0
