# A power line north of home: five lattice towers 130 m apart running east-west, three phases on each side of
# the towers' cross-arms, catenary conductors between consecutive towers.
name: power_line
seed: 2
home:
  lat_deg: 47.397742
  lon_deg: 8.545594
  alt_amsl_m: 488.0
  yaw_deg: 0.0
electric_towers:
  - &tower {name: et1, position_ned_m: [150.0, -260.0], height_m: 31.88, base_width_m: 6.5, top_width_m: 1.6,
            bracing_panels: 9, bracing: x, yaw_deg: 0.0,
            cross_arms: [{height_m: 20.5, half_length_m: 6.0}, {height_m: 24.5, half_length_m: 5.0},
                         {height_m: 28.5, half_length_m: 4.0}]}
  - {<<: *tower, name: et2, position_ned_m: [150.0, -130.0]}
  - {<<: *tower, name: et3, position_ned_m: [150.0, 0.0]}
  - {<<: *tower, name: et4, position_ned_m: [150.0, 130.0], bracing: k}
  - {<<: *tower, name: et5, position_ned_m: [150.0, 260.0]}
conductors:
  - {towers: [et1, et2, et3, et4, et5], sag_m: 4.5, diameter_m: 0.06}
trees:
  - {name: tree1, position_ned_m: [60.0, -70.0], height_m: 12.0, crown_radius_m: 3.2}
  - {name: tree2, position_ned_m: [100.0, 60.0], height_m: 10.0, crown_radius_m: 2.8}
  - {name: tree3, position_ned_m: [230.0, 40.0], height_m: 13.0, crown_radius_m: 3.4}
light:
  sun_azimuth_deg: 220.0
  sun_elevation_deg: 35.0
haze:
  density_per_m: 0.0005
