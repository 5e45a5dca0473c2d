# Two vehicles, two towers: the fleet world. uav1 starts at home and uav2 200 m east of it (python -m sitl run
# --spawn 0,200), both facing north; each has its tower about 100 m ahead, and the other's 64 deg off its axis,
# out of its 90 deg view. The towers differ (31.88 m, the paper's, and 24 m) so that a vehicle that measured the
# other's would be seen to. The sun and the ground texture are not the paper world's.
name: fleet
seed: 5
home:
  lat_deg: 47.397742
  lon_deg: 8.545594
  alt_amsl_m: 488.0
  yaw_deg: 0.0
electric_towers:
  - name: et_west
    position_ned_m: [100.0, 0.0]
    height_m: 31.88
    base_width_m: 6.5
    top_width_m: 1.6
    waist_fraction: 0.62
    bracing_panels: 9
    bracing: x
    yaw_deg: 90.0
    cross_arms:
      - {height_m: 20.5, half_length_m: 6.0, insulator_length_m: 2.2}
      - {height_m: 24.5, half_length_m: 5.0, insulator_length_m: 2.2}
      - {height_m: 28.5, half_length_m: 4.0, insulator_length_m: 2.0}
  - name: et_east
    position_ned_m: [95.0, 200.0]
    height_m: 24.0
    base_width_m: 5.0
    top_width_m: 1.2
    waist_fraction: 0.6
    bracing_panels: 7
    bracing: x
    yaw_deg: 0.0
    cross_arms:
      - {height_m: 17.0, half_length_m: 4.5, insulator_length_m: 1.8}
      - {height_m: 20.5, half_length_m: 3.5, insulator_length_m: 1.6}
trees:
  - {name: tree1, position_ned_m: [45.0, -60.0], height_m: 11.0, crown_radius_m: 3.0}
  - {name: tree2, position_ned_m: [150.0, 260.0], height_m: 12.0, crown_radius_m: 3.2}
buildings:
  - {name: shed, position_ned_m: [20.0, 100.0], size_m: [10.0, 6.0, 4.0], roof_height_m: 2.0, yaw_deg: 10.0}
ground:
  texture_scale_m: 35.0
light:
  sun_azimuth_deg: 160.0
  sun_elevation_deg: 45.0
haze:
  density_per_m: 0.0005
