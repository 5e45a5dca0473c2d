# A test world for the tower mission with other dimensions than the paper's: a 24 m tower, narrower, about 108 m
# away, west of north (bearing -22 deg), with its cross-arms along the line of sight; trees and a barn around.
name: tower_test
seed: 7
home:
  lat_deg: 47.397742
  lon_deg: 8.545594
  alt_amsl_m: 488.0
  yaw_deg: 0.0
electric_towers:
  - name: et_test
    position_ned_m: [100.0, -40.0]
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
  - {name: tree1, position_ned_m: [55.0, 60.0], height_m: 10.0, crown_radius_m: 3.0}
  - {name: tree2, position_ned_m: [150.0, -95.0], height_m: 12.0, crown_radius_m: 3.2}
buildings:
  - {name: shed, position_ned_m: [30.0, -70.0], size_m: [10.0, 6.0, 4.0], roof_height_m: 2.0, yaw_deg: -15.0}
ground:
  texture_scale_m: 30.0
light:
  sun_azimuth_deg: 140.0
  sun_elevation_deg: 40.0
haze:
  density_per_m: 0.0005
