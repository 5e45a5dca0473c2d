# Ranges of the SITL camera's randomised scenes for training data (sitl/camera/randomize.py).
# Every draw is uniform in [lo, hi]. Heights are truth heights (turbine: Mercedes tip; tower: peak).
turbine_tip_height_m: [50.0, 150.0]
tower_height_m: [20.0, 60.0]
hub_fraction: [0.56, 0.70]          # hub height / tip height
rotor_speed_rpm: [0.0, 20.0]        # 0 = stationary
turning_share: 0.6                  # share of turbines that turn
target_distance_m: [60.0, 600.0]    # from the camera
sun_azimuth_deg: [0.0, 360.0]
sun_elevation_deg: [10.0, 80.0]
ambient: [0.25, 0.55]
diffuse: [0.45, 0.85]
exposure: [0.7, 1.35]
haze_density_per_m: [0.0, 0.0015]
turbine_grey: [0.7, 0.97]
tower_grey: [0.3, 0.7]
ground_green: [0.3, 0.55]           # G of colour_a; R and B follow with a random tint
sky_zenith_blue: [0.7, 0.95]
trees: [0, 30]
buildings: [0, 4]
distractor_radius_m: [40.0, 600.0]
camera_height_m: [5.0, 120.0]
camera_roll_deg: [-8.0, 8.0]
camera_pitch_deg: [-15.0, 20.0]
camera_yaw_offset_deg: [-35.0, 35.0]  # from looking straight at the target
noise_sigma_dn: [0.0, 4.0]
blur_sigma_px: [0.0, 1.2]
