# 450-class quad-X for JSBSim (docs/sitl_vehicle.md). Every figure of the vehicle lives here once:
# the JSBSim model (sitl/dynamics/model_xml.py) and the mixer (sitl/autopilot/mixer.py) both derive from it.
name: quadx
mass_kg: 1.5
inertia_kgm2: {xx: 0.015, yy: 0.015, zz: 0.028}
# Rotor hubs: at arm_length_m from the centre on the 45 deg diagonals, rotor_height_m above the CG.
# Order and spin are PX4 quad-X: 0 front-right ccw, 1 rear-left ccw, 2 front-left cw, 3 rear-right cw.
arm_length_m: 0.225
rotor_height_m: 0.03
# Per-rotor thrust T = motor_thrust_max_n * out^2, out = first-order lag (motor_time_constant_s) of the command 0..1.
motor_thrust_max_n: 8.0
motor_time_constant_s: 0.03
# Reaction torque about body z = +-yaw_torque_coeff_m * T (ccw rotor: + = nose right).
yaw_torque_coeff_m: 0.016
# Isotropic drag F = 0.5 rho V^2 * drag_area_m2 * drag_coeff against the air-relative velocity.
drag_area_m2: 0.05
drag_coeff: 1.0
# Linear aerodynamic damping of the body rates, M = -rate_damping_nms * omega (each axis).
rate_damping_nms: 0.003
# Four STRUCTURE feet at (+-foot_half_span_m, +-foot_half_span_m) and foot_depth_m below the CG.
# Ground-contact rules: wn = sqrt(4k/m), wn*dt <= 0.5 at 400 Hz; zeta = 4c / (2 sqrt(4k m)) in 0.7..1.
# k = 1500 N/m, c = 45 N s/m -> wn = 63 rad/s (wn*dt = 0.16), zeta = 0.95, static sink 2.45 mm.
foot_half_span_m: 0.12
foot_depth_m: 0.10
foot_spring_npm: 1500.0
foot_damping_nspm: 45.0
foot_static_friction: 0.8
foot_dynamic_friction: 0.5
