# A wind farm north of home: six turbines in two rows, only some of them turning (paper Fig. 4).
name: wind_farm
seed: 1
home:
  lat_deg: 47.397742
  lon_deg: 8.545594
  alt_amsl_m: 488.0
  yaw_deg: 0.0
turbines:
  - {name: wt1, position_ned_m: [180.0, -160.0], tower_height_m: 58.0, hub_height_m: 60.0, blade_length_m: 32.0,
     nacelle_yaw_deg: 190.0, rotor_speed_rpm: 15.0, rotor_phase_deg: 0.0}
  - {name: wt2, position_ned_m: [200.0, 10.0], tower_height_m: 58.0, hub_height_m: 60.0, blade_length_m: 32.0,
     nacelle_yaw_deg: 190.0, rotor_speed_rpm: 0.0, rotor_phase_deg: 35.0}
  - {name: wt3, position_ned_m: [220.0, 180.0], tower_height_m: 58.0, hub_height_m: 60.0, blade_length_m: 32.0,
     nacelle_yaw_deg: 190.0, rotor_speed_rpm: 0.0, rotor_phase_deg: 80.0}
  - {name: wt4, position_ned_m: [480.0, -250.0], tower_height_m: 73.0, hub_height_m: 75.5, blade_length_m: 40.0,
     tower_base_radius_m: 2.4, tower_top_radius_m: 1.4, nacelle_yaw_deg: 185.0, rotor_speed_rpm: 12.0,
     rotor_phase_deg: 50.0}
  - {name: wt5, position_ned_m: [500.0, -20.0], tower_height_m: 73.0, hub_height_m: 75.5, blade_length_m: 40.0,
     tower_base_radius_m: 2.4, tower_top_radius_m: 1.4, nacelle_yaw_deg: 185.0, rotor_speed_rpm: 0.0,
     rotor_phase_deg: 100.0}
  - {name: wt6, position_ned_m: [520.0, 220.0], tower_height_m: 73.0, hub_height_m: 75.5, blade_length_m: 40.0,
     tower_base_radius_m: 2.4, tower_top_radius_m: 1.4, nacelle_yaw_deg: 185.0, rotor_speed_rpm: 10.0,
     rotor_phase_deg: 10.0}
trees:
  - {name: tree1, position_ned_m: [70.0, -60.0], height_m: 12.0, crown_radius_m: 3.0}
  - {name: tree2, position_ned_m: [85.0, 70.0], height_m: 10.0, crown_radius_m: 2.8}
  - {name: tree3, position_ned_m: [95.0, 80.0], height_m: 9.0, crown_radius_m: 2.5}
  - {name: tree4, position_ned_m: [300.0, -90.0], height_m: 14.0, crown_radius_m: 3.6}
  - {name: tree5, position_ned_m: [330.0, 110.0], height_m: 11.0, crown_radius_m: 3.0}
buildings:
  - {name: farmhouse, position_ned_m: [-40.0, 80.0], size_m: [14.0, 10.0, 6.0], roof_height_m: 4.0, yaw_deg: 10.0}
light:
  sun_azimuth_deg: 160.0
  sun_elevation_deg: 40.0
haze:
  density_per_m: 0.0006
