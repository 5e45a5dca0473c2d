# Tracking and localisation defaults (companion/perception, companion/estimation; docs/perception.md).
# Pixels are px of the 640x480 camera image, times in s, angles in degrees where the key ends in _deg.

edges:                       # masked Canny (paper III.C, III.D)
  blur_ksize: 3              # Gaussian pre-blur kernel (odd, 1 = none)
  low_threshold: 20.0        # Canny hysteresis thresholds (grey-level gradient, L2); both null -> median-derived:
  high_threshold: 60.0       #   low = (1 - sigma) * median, high = (1 + sigma) * median of the crop (weak on
                             #   mostly-sky crops: only the edges against the sky survive)
  auto_sigma: 0.33
  min_high_threshold: 20.0   # floor of the median-derived high threshold (flat crops give no edges)
  max_points: 100            # LK seeds: edge points thinned on a grid to at most this many
  grid_px: 4                 # thinning cell size
  top_tolerance_px: 2.0      # "uppermost" = within this many rows of the top edge point
  horizon_above_px: 3.0      # looking down on the measured top: edges from this far above the level line ...
  horizon_below_px: 8.0      # ... to this far below it are the horizon's (it dips below level), not the top's

motion:                      # eq. (7) frame difference + hysteresis
  frame_gap: 3               # difference with the frame this many frames earlier (1 = eq. 7 literally): slow or
                             #   far blades move further while hover jitter does not grow
  diff_threshold: 10         # grey levels: |I_t - I_{t-gap}| above this is motion (rendered blades vs haze: ~20-40)
  max_shift_px: 3.0          # hover jitter compensation: phase-correlation shift of the box crop up to this (0 = off)
  jitter_px: 2.5             # residual jitter: on edges motion needs diff > threshold + jitter_px*|grad I| (0 = off)
  min_blob_px: 4             # 8-connected motion blobs smaller than this are specks (flickering aliased edges)
  open_ksize: 1              # morphological opening (1 = none: it would erase far, 1-2 px wide blades)
  close_ksize: 3             # morphological closing (fills the moving blades)
  on_fraction: 0.004         # share of the box that must move to count as a moving frame
  off_fraction: 0.0015       # below this share the frame counts as still
  on_frames: 3               # consecutive moving frames to switch to "rotating"
  off_frames: 6              # consecutive still frames to switch back

blades:                      # eq. (8) fit
  min_frames: 12             # frames of motion before a fit is tried
  angle_bins: 90             # angular bins for the rotor disc boundary
  radius_percentile: 50.0    # of the per-bin outermost moving radius about the fitted centre: l_b
  min_radius_px: 6.0
  residual_gate_deg: 6.0     # robust refit: drop angle samples further than this from the first fit
  n_blades: 3

tracker:                     # pyramidal LK + 8-state constant-velocity Kalman (paper III.D)
  win_px: 11
  max_level: 2
  max_iter: 10
  eps: 0.03
  fb_max_px: 1.0             # forward-backward error gate
  min_points: 8              # fewer surviving points -> ask the detector for a re-seed
  refresh_fraction: 0.5      # fewer than this share of the seeded points -> re-seed from Canny in the current box
  ransac_px: 2.0             # RANSAC inlier distance of the seed->now similarity: points not moving with the object drop
  max_coast_frames: 12       # frames the Kalman filter predicts without a measurement before the track is lost
  q_pos: 4.0                 # process noise: white acceleration of the centre (px/s^2)^2 spectral density
  q_area_rel: 0.5            #   of the area, relative (1/s^2)^2 * area^2
  q_ratio: 0.05              #   of the ratio (1/s^2)^2
  r_pos_px: 2.0              # measurement noise std of centre (px)
  r_area_rel: 0.05           #   of area, relative
  r_ratio: 0.05              #   of ratio

ekf:                         # eq. (12) process, eq. (4) measurement
  pixel_sigma_px: 2.0        # measurement noise std of (u, v)
  velocity_sigma_mps: 0.2    # process noise: error of the GPS velocity v_c and the attitude (Q += (sigma*dt)^2 I per
                             #   step); 0.05 held a 1 m depth error through the stand-off in flight, 0.2 halved it
  gyro_sigma_radps: 0.001    # process noise: gyro error (Q += (sigma*dt)^2 [x]x [x]x^T, across the ray)
  depth_sigma_rel: 0.2       # initial std of x_c along the ray, relative to the initial depth, where the depth's own
                             #   std is not known
  depth_row_sigma_px: 1.5    # error of a top's row at one sighting (px; measured rms 1.5 px over 10 flights: tracker
                             #   and attitude estimate): the std of a depth from two sightings (eq. 4), with which the
                             #   EKF starts from the climb's depth and takes in the stand-off's
  gate_chi2: 13.8            # Mahalanobis^2 gate (chi2, 2 dof, p = 0.001)
  min_depth_m: 0.5           # state with x_c below this (behind or at the camera) resets the filter
  max_depth_m: 5000.0
  max_dt_s: 0.5              # a predict longer than this is split into sub-steps (Q per sub-step)
  max_gap_s: 5.0             # a gap longer than this resets the filter (the caller re-initialises); dt < 0 is ignored
  reset_after_gated: 10      # this many consecutive gated measurements reset the filter (the target changed)
  parallax_min_mps: 0.15     # parallax gate: camera speed across the ray below which updates leave the depth alone
  parallax_full_mps: 0.4     #   ... and above which the update is the plain EKF (linear in between)

servo:                       # lambda, eqs. (9)-(10) (the eq. 11 step's bound: the mission's turbine.servo_max_step_m)
  lambda_m_steps: 3          # m: consecutive non-zero altitude steps with a steady lambda
  lambda_rel_tol: 0.05       # "steady": |d lambda| <= this share of lambda
  min_dz_m: 0.2              # altitude differences below this are not a step
