"""Mission configuration (``configs/mission/*.yaml``): what to measure, the calibrated hover pose, each step's
limits, timeouts and fallbacks, and the safety envelope every setpoint is held to.

World local NED (m, relative to home), yaw in degrees from north where the key ends in ``_deg``, times in seconds of
the autopilot's clock, pixels of the camera image. docs/architecture.md describes the steps these keys tune.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from configs.loader import Strict, load_model




class SafetyConfig(Strict):
    """The envelope every mission setpoint is clipped to (checked again by the bridge's own limits)."""

    geofence_radius_m: float = Field(400.0, gt=5.0, le=5000.0, description="horizontal distance from home")
    max_altitude_m: float = Field(120.0, gt=2.0, le=500.0, description="above home")
    min_altitude_m: float = Field(2.0, ge=0.5, le=50.0, description="above home, outside take-off and landing")
    max_speed_mps: float = Field(4.0, gt=0.1, le=15.0, description="horizontal and vertical setpoint speed")
    link_lost_hold_s: float = Field(0.5, gt=0.0, le=60.0,
                                    description="telemetry silent this long: the mission pauses (fault, a hold of the "
                                                "last known position streamed) until the state is read again")
    on_link_restored: Literal["resume", "abort"] = Field(
        "resume", description="after a pause for lost telemetry, once the vehicle's state is read again: resume the "
                              "step from where the vehicle is, or abort (on_abort)")
    link_abort_s: float = Field(60.0, gt=0.0, le=3600.0,
                                description="telemetry silent this long: the companion stops (the autopilot's own "
                                            "offboard-loss failsafe has long acted)")
    camera_lost_s: float = Field(1.0, gt=0.0, le=30.0, description="no good frame this long: fault, hold")
    camera_abort_s: float = Field(30.0, gt=0.0, le=600.0, description="no good frame this long: abort")
    frame_max_age_s: float = Field(0.5, gt=0.0, le=5.0,
                                   description="a frame older than this behind the newest telemetry is stale: not "
                                               "used (counted as bad; only stale frames: the camera fault, hold)")
    offboard_retries: int = Field(3, ge=0, le=20,
                                  description="OFFBOARD/GUIDED refused (or the vehicle not ready): tries again this "
                                              "many times before the companion gives up")
    offboard_retry_s: float = Field(2.0, gt=0.0, le=60.0, description="wait between OFFBOARD/GUIDED tries")


class HoverConfig(Strict):
    """The calibrated hover pose the measurement starts from (level, facing ``heading_deg``)."""

    altitude_m: float = Field(5.0, ge=1.0, le=100.0, description="above home")
    heading_deg: float = Field(0.0, ge=-180.0, le=360.0)
    settle_s: float = Field(2.0, ge=0.0, le=30.0)
    timeout_s: float = Field(40.0, gt=0.0, le=600.0)


class SettleConfig(Strict):
    """When a position step counts as reached: inside these tolerances for ``hold_s``."""

    position_m: float = Field(0.3, gt=0.0, le=5.0)
    speed_mps: float = Field(0.2, gt=0.0, le=2.0)
    yaw_deg: float = Field(2.0, gt=0.0, le=30.0)
    tilt_deg: float = Field(3.0, gt=0.0, le=30.0)
    hold_s: float = Field(0.8, ge=0.0, le=10.0)
    step_timeout_s: float = Field(40.0, gt=0.0, le=600.0, description="one step not reached in this long: fallback")


class DetectConfig(Strict):
    """Detecting the configured class in the hover; a yaw scan when nothing is in view."""

    frames: int = Field(4, ge=1, le=100, description="frames looked at per detection")
    min_hits: int = Field(3, ge=1, le=100, description="of which at least this many must hold the class")
    min_confidence: float = Field(0.4, gt=0.0, lt=1.0)
    timeout_s: float = Field(6.0, gt=0.0, le=120.0)
    bearing_hint_deg: float | None = Field(None, ge=-180.0, le=360.0,
                                           description="with several in view: the one nearest this bearing")
    scan_step_deg: float = Field(60.0, gt=5.0, le=120.0)
    retries: int = Field(3, ge=0, le=20, description="failed re-detections in a step before the step aborts")

    @model_validator(mode="after")
    def _check(self) -> "DetectConfig":
        if self.min_hits > self.frames:
            raise ValueError("min_hits must not exceed frames")
        return self


class AlignConfig(Strict):
    """Yaw onto the target, eq. (6)."""

    tolerance_px: float = Field(6.0, gt=0.0, le=100.0, description="|u - cx| of the box centre")
    max_iterations: int = Field(4, ge=1, le=20)


class ApproachConfig(Strict):
    """Planar approach with a doubling step; the box-size stop rule (docs/architecture.md)."""

    first_step_m: float = Field(1.0, gt=0.0, le=20.0)
    max_step_m: float = Field(32.0, gt=0.0, le=200.0)
    stop_height_share: float = Field(1.0 / 3.0, gt=0.05, lt=0.95,
                                     description="stop when the box is this share of the image height")
    top_margin_px: float = Field(40.0, ge=0.0, le=400.0,
                                 description="... or when the box top comes within this of the image top")
    overshoot_margin: float = Field(0.8, gt=0.0, le=1.0,
                                    description="a step covers at most this share of the predicted distance left")
    max_distance_m: float = Field(300.0, gt=1.0, le=3000.0)


class ClimbConfig(Strict):
    """Climb until the top point sits on the image's centre row; steps double, bounded by the predicted rest."""

    first_step_m: float = Field(1.0, gt=0.0, le=10.0)
    max_step_m: float = Field(16.0, gt=0.0, le=100.0)
    tolerance_px: float = Field(2.0, gt=0.0, le=50.0, description="|v_top - cy| that ends the climb")
    overshoot_margin: float = Field(0.9, gt=0.0, le=1.0)
    min_step_m: float = Field(0.1, gt=0.0, le=5.0)
    measure_frames: int = Field(5, ge=1, le=100, description="frames averaged at each settled step")
    max_iterations: int = Field(16, ge=1, le=100)


class FinalApproachConfig(Strict):
    """The trajectory to the stand-off, followed by the path-following controller while the EKF refines."""

    standoff_m: float = Field(20.0, ge=3.0, le=500.0, description="horizontal distance to the target's top")
    depth_margin: float = Field(0.03, ge=0.0, le=0.5,
                                description="the stand-off goal lies this share of the measured depth further out: "
                                            "the stand-off holds even when the depth is that much too long")
    altitude_offset_m: float = Field(4.0, ge=0.0, le=50.0,
                                     description="the stand-off lies this far above the measured top: the top is "
                                                 "seen below the horizon, not on it, where its edge is ambiguous")
    parallax_offset_m: float = Field(6.0, ge=0.0, le=100.0,
                                     description="the trajectory's middle passes this far to the side: parallax "
                                                 "for the EKF's depth (0 = straight at the target)")
    hold_s: float = Field(3.0, ge=0.0, le=120.0)
    refine_dz_m: float = Field(8.0, ge=0.0, le=20.0,
                               description="at the stand-off: measure the top's row, climb this far, measure "
                                           "again: height and depth from the two rows at close range (0 = off)")
    refine_speed_mps: float = Field(1.0, gt=0.05, le=10.0, description="the refinement's climb speed")
    refine_frames: int = Field(10, ge=1, le=100, description="frames averaged at each of the refinement's two "
                                                             "sightings (one outlier of 5 frames cost 3.8 px)")
    top_gate_px: float = Field(20.0, gt=0.0, le=1000.0,
                               description="after the climb, a tracked top farther than this from where the measured "
                                           "top projects is another contour, not the top: the EKF and the "
                                           "refinement's sightings leave it out")
    track_redetect_frames: int = Field(6, ge=1, le=1000, description="a detector re-seed every this many frames")
    timeout_margin_s: float = Field(30.0, gt=0.0, le=600.0, description="beyond the trajectory's duration")


class TurbineConfig(Strict):
    """The wind turbine's own steps: active inference at the hover, the blade fit (eq. 8), lambda (eqs. 9-10) and the
    servoing onto the upper blade tip at the 'Mercedes' orientation (eq. 11)."""

    predictor: Literal["clock", "none"] = Field(
        "clock", description="when to take the detection at the hover: 'clock' waits for the confidence peak predicted "
                             "from the blade period and the folded confidence of the hover's frames; 'none' takes "
                             "the frames as they come (the standard inference)")
    calibration_s: float = Field(6.0, ge=1.0, le=60.0,
                                 description="hover frames the period and the peak are measured on (two or more periods)")
    min_period_s: float = Field(0.5, gt=0.0, le=30.0, description="shortest blade period searched (36 rpm, 3 blades)")
    max_period_s: float = Field(2.5, gt=0.0, le=30.0, description="longest blade period searched (8 rpm, 3 blades)")
    fit_frames: int = Field(20, ge=8, le=500, description="motion frames (eq. 7) per blade fit (eq. 8) at a settled pose")
    still_deg: float = Field(0.5, gt=0.0, le=5.0,
                             description="a frame difference enters the blade fit only where the camera turned less "
                                         "than this between its two frames, as the autopilot's attitude says (0.5 "
                                         "deg: 2.8 px at f 320 px, within the jitter registration's 3 px; its "
                                         "estimate's noise alone moves it 0.1-0.2 deg between frames)")
    speed_tolerance: float = Field(0.15, gt=0.0, le=1.0,
                                   description="a blade fit whose speed differs from the hover's blade period by more "
                                               "than this share is not used")
    phase_span_s: float = Field(120.0, ge=0.0, le=600.0,
                                description="blade fits are made at each sighting until theirs span this long: the "
                                            "rotor's phase is then known for minutes, and the sightings measure "
                                            "tips only")
    tip_frames: int = Field(3, ge=1, le=50, description="'Mercedes' frames whose measured tips make one sighting")
    still_frames: int = Field(5, ge=1, le=50,
                              description="a still rotor: frames whose hub and blade length (measured from the blades' "
                                          "lines) make one sighting of the tip a blade straight up would have")
    still_timeout_s: float = Field(4.0, gt=0.0, le=60.0,
                                   description="a still rotor: how long the still_frames of one sighting may take")
    still_step_m: float = Field(3.0, gt=0.0, le=20.0,
                                description="a still rotor: the climb's steps, a sighting after each (the rows against "
                                            "the altitudes give the height, eq. 4 over all of them)")
    still_sightings: int = Field(8, ge=3, le=50, description="a still rotor: the most sightings of the climb")
    still_blade_tol: float = Field(0.05, gt=0.0, le=0.5,
                                   description="a still rotor: frames whose blade length (px) is off the first "
                                               "sighting's by more than this share are left out (the climb keeps "
                                               "the distance)")
    still_horizon_margin_px: float = Field(15.0, ge=0.0, le=200.0,
                                           description="a still rotor: the climb stops before its lowest tip comes "
                                                       "this close above the level line (below it the ground is "
                                                       "behind the blades, and they are not measured)")
    mercedes_window_deg: float = Field(8.0, gt=0.0, le=30.0,
                                       description="frames this close to a blade straight up (as the rotor's phase "
                                                   "predicts it, and as the tip's column against the hub's measures "
                                                   "it) show its tip, moved to where it stands with the blade straight"
                                                   " up: 12.5 Hz frames at 14 rpm lie 6.7 deg apart")
    lambda_step_m: float = Field(1.0, gt=0.0, le=10.0, description="the altitude steps lambda is estimated from")
    lambda_max_steps: int = Field(6, ge=2, le=50,
                                  description="lambda steps before the servoing starts with the estimate so far")
    servo_max_step_m: float = Field(16.0, gt=0.0, le=100.0, description="bound of one eq. (11) altitude step")
    tolerance_px: float = Field(2.0, gt=0.0, le=50.0, description="|e| of the predicted tip that ends the servoing")
    servo_max_iterations: int = Field(10, ge=1, le=100)
    refit_retries: int = Field(3, ge=0, le=20, description="blade fits that fail in a row before the mission aborts")
    top_margin_px: float = Field(80.0, ge=0.0, le=400.0,
                                 description="the approach stops when the box top comes this close to the image's "
                                             "top row: the box follows the blades, whose highest can lie half a "
                                             "blade below the 'Mercedes' tip, which must stay in view with sky "
                                             "above it")
    standoff_m: float = Field(40.0, ge=10.0, le=500.0,
                              description="the final approach's horizontal distance to the measured tip (the rotor's "
                                          "plane): the closest the vehicle comes to the swept disc")
    refine_agree_m: float = Field(0.75, gt=0.0, le=20.0,
                                  description="the stand-off's height is used only within this of the servoing's "
                                              "(their errors: 0.1-0.45 m at 140 m, 0.1-0.2 m at 44 m in 4 flights)")
    refine_depth_tol: float = Field(0.05, gt=0.0, le=1.0,
                                    description="... and only where its depth is the distance flown to the tip within "
                                                "this share (a wrong tip at one of its two rows makes the depth "
                                                "wrong: 14 % once)")
    standoff_below_tip_m: float = Field(4.0, ge=0.0, le=50.0,
                                        description="the stand-off lies this far below the tip: the tip is seen "
                                                    "against the sky, not the horizon")


class MissionConfig(Strict):
    target: Literal["electric_tower", "wind_turbine"] = "electric_tower"
    end: Literal["hold", "land", "return"] = Field("hold", description="what the vehicle does after the report")
    on_abort: Literal["hold", "land", "return"] = "return"
    perception_threads: int = Field(1, ge=1, le=16, description="torch threads of the detector (measured: 1)")
    safety: SafetyConfig = SafetyConfig()
    hover: HoverConfig = HoverConfig()
    settle: SettleConfig = SettleConfig()
    detect: DetectConfig = DetectConfig()
    align: AlignConfig = AlignConfig()
    approach: ApproachConfig = ApproachConfig()
    climb: ClimbConfig = ClimbConfig()
    final: FinalApproachConfig = FinalApproachConfig()
    turbine: TurbineConfig = TurbineConfig()


def load_mission(path: str = "default") -> MissionConfig:
    """Load ``configs/mission/<path>.yaml`` (or a file path); errors name the file, the key and the range."""
    return load_model(MissionConfig, path, kind="mission")
