# The companion's mission (configs/mission.py holds the ranges; docs/architecture.md the steps).
# World local NED relative to home, metres, seconds of the autopilot's clock, pixels of the camera image.
target: electric_tower
end: hold                  # after the report: hold | land | return
on_abort: return           # after an abort: hold | land | return
perception_threads: 1      # torch threads of the detector: 1 measured faster than 2 with the SITL sharing 2 cores
safety:
  geofence_radius_m: 400.0
  max_altitude_m: 120.0
  min_altitude_m: 2.0
  max_speed_mps: 4.0
  link_lost_hold_s: 0.5      # telemetry silent this long: pause, hold the last known position (50 Hz telemetry)
  on_link_restored: resume  # resume | abort, once the state is read again after such a pause
  link_abort_s: 60.0
  camera_lost_s: 1.0
  camera_abort_s: 30.0
  frame_max_age_s: 0.5      # a frame this far behind the newest telemetry is stale: not used
  offboard_retries: 3       # OFFBOARD/GUIDED refused after the companion's take-off: tries again, then returns
  offboard_retry_s: 2.0
hover:                     # the calibrated hover pose: level, facing heading_deg
  altitude_m: 5.0
  heading_deg: 0.0
  settle_s: 2.0
  timeout_s: 40.0
settle:                    # a step is reached inside these for hold_s
  position_m: 0.3
  speed_mps: 0.2
  yaw_deg: 2.0
  tilt_deg: 3.0
  hold_s: 0.8
  step_timeout_s: 40.0
detect:
  frames: 4
  min_hits: 3
  min_confidence: 0.4
  timeout_s: 6.0
  bearing_hint_deg: null   # several of the class in view: the one nearest this bearing (null: the nearest,
                           #   the tallest box once its off-axis magnification is taken out)
  scan_step_deg: 60.0
  retries: 3
align:                     # eq. (6)
  tolerance_px: 6.0
  max_iterations: 4
approach:                  # planar approach: 1, 2, 4, ... m, each step re-detected and re-aligned
  first_step_m: 1.0
  max_step_m: 32.0
  stop_height_share: 0.45    # stop when the box is 45 % of the image height (216 px) ...
  top_margin_px: 40.0        # ... or its top within 40 px of the image top (the whole target stays in view)
  overshoot_margin: 0.8
  max_distance_m: 300.0
climb:                     # until the top point is on the centre row
  first_step_m: 1.0
  max_step_m: 16.0
  tolerance_px: 2.0
  overshoot_margin: 0.9
  min_step_m: 0.1
  measure_frames: 5
  max_iterations: 16
final:                     # trajectory QP + path following to the stand-off while the EKF refines
  standoff_m: 20.0
  depth_margin: 0.03         # aim 3 % of the measured depth further out: the stand-off holds with a depth 3 % long
  altitude_offset_m: 4.0     # the stand-off 4 m above the top: the top seen below the horizon (64 px at 20 m), not on it
  parallax_offset_m: 6.0     # the middle of the trajectory 6 m to the side: parallax, so the EKF refines the depth
  hold_s: 3.0
  refine_dz_m: 8.0           # at the stand-off: the top's row, 8 m higher the row again: height and depth at close
                             #   range; the climb is parallax for the EKF
  refine_speed_mps: 1.0      # slowly: each frame of that climb is parallax for the EKF (8 s, 100 frames)
  refine_frames: 10          # frames (medians) at each of the refinement's two sightings
  top_gate_px: 20.0          # a tracked top this far from the measured top's projection is not the top. Measured over
                             #   13 flights: the top within 11 px of it (p99 4-10 px); in 4 flights it jumped 44-78 px
                             #   to another contour for 3.7 s of the refinement climb, where the EKF reset twice
  track_redetect_frames: 6
  timeout_margin_s: 30.0
turbine:                   # the wind turbine's steps (target: wind_turbine)
  predictor: clock           # clock: detect at the confidence peak predicted from the hover's frames | none
  calibration_s: 6.0         # hover frames for the blade period (appearance) and the confidence peak
  min_period_s: 0.5          # blade periods searched (3 blades: 36 .. 8 rpm)
  max_period_s: 2.5
  fit_frames: 20             # motion frames (eq. 7) per blade fit (eq. 8) at a settled pose
  still_deg: 0.5             # a frame difference counts only where the camera turned less than this between its frames
  speed_tolerance: 0.15      # a fit 15 % off the hover's blade period is not used
  phase_span_s: 120.0        # fits at each sighting until they span this long: over the climb's ~70 s the phase
                             #   is pinned to ~0.05 %, enough to find the tip at the stand-off a minute later
  tip_frames: 3              # 'Mercedes' frames (one per blade period) whose measured tips make one sighting
  still_frames: 5            # a still rotor: frames of hub and blade length (from the blades' lines) per sighting
  still_timeout_s: 4.0       # ... within this long
  still_step_m: 3.0          # a still rotor: climb steps, a sighting after each, the rows against the altitudes fitted
  still_sightings: 8         # ... at most this many sightings
  still_horizon_margin_px: 15.0  # ... stopping before the lowest tip comes this close above the level line
  still_blade_tol: 0.05      # ... frames whose blade length is 5 % off the first sighting's are left out
  mercedes_window_deg: 8.0   # a frame this close to a blade straight up shows the tip (moved to straight up)
  lambda_step_m: 1.0         # eq. (9)-(10): lambda from 1 m steps until it holds for servo.lambda_m_steps steps
  lambda_max_steps: 6        # ... or this many steps: the servoing goes on with the estimate so far
  servo_max_step_m: 16.0     # bound of one eq. (11) step
  tolerance_px: 2.0          # |e| of the predicted tip that ends the servoing
  servo_max_iterations: 10
  refit_retries: 3
  top_margin_px: 80.0        # the approach stops with the box top this far below the image top (the box follows
                             #   the blades; the 'Mercedes' tip can be half a blade higher, and needs sky above it)
  standoff_m: 40.0           # the final approach ends this far from the rotor's plane (horizontally) ...
  refine_agree_m: 0.75       # the stand-off's height is used only within this of the servoing's
  refine_depth_tol: 0.05     # ... and where its depth is the distance flown to the tip within 5 %
  standoff_below_tip_m: 4.0  # ... and this far below the tip: the tip against the sky; the refinement descends
