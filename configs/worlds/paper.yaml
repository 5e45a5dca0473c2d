# The paper's reference world: one wind turbine whose upper blade tip at the 'Mercedes' orientation stands
# 77.48 m above the ground (hub_height_m + blade_length_m = 50.0 + 27.48) and one electric tower 31.88 m high,
# both roughly north of home (home yaw 0 = north faces them), 130-160 m away.
name: paper
seed: 0
home:
  lat_deg: 47.397742
  lon_deg: 8.545594
  alt_amsl_m: 488.0
  yaw_deg: 0.0
turbines:
  - name: wt1
    position_ned_m: [155.0, -35.0]
    tower_height_m: 48.0
    tower_base_radius_m: 2.1
    tower_top_radius_m: 1.25
    hub_height_m: 50.0
    blade_length_m: 27.48
    blade_root_chord_m: 2.6
    blade_tip_chord_m: 0.6
    hub_radius_m: 1.4
    nacelle_yaw_deg: 180.0      # the hub faces south, towards home
    rotor_speed_rpm: 14.0
    rotor_phase_deg: 20.0
electric_towers:
  - name: et1
    position_ned_m: [130.0, 45.0]
    height_m: 31.88
    base_width_m: 6.5
    top_width_m: 1.6
    waist_fraction: 0.62
    bracing_panels: 9
    bracing: x
    yaw_deg: 90.0               # cross-arms run east-west, across the line of sight
    cross_arms:
      - {height_m: 20.5, half_length_m: 6.0, insulator_length_m: 2.2}
      - {height_m: 24.5, half_length_m: 5.0, insulator_length_m: 2.2}
      - {height_m: 28.5, half_length_m: 4.0, insulator_length_m: 2.0}
trees:
  - {name: tree1, position_ned_m: [60.0, -80.0], height_m: 11.0, crown_radius_m: 3.0}
  - {name: tree2, position_ned_m: [68.0, -92.0], height_m: 9.0, crown_radius_m: 2.6}
  - {name: tree3, position_ned_m: [210.0, 120.0], height_m: 13.0, crown_radius_m: 3.5}
buildings:
  - {name: barn, position_ned_m: [40.0, 95.0], size_m: [16.0, 9.0, 5.0], roof_height_m: 3.0, yaw_deg: 20.0}
ground:
  texture_scale_m: 40.0
light:
  sun_azimuth_deg: 200.0
  sun_elevation_deg: 50.0
haze:
  density_per_m: 0.0004
