"""Typed hand-overs of the mission: the vehicle's state, what perception made of a frame, what the mission asks for.

World local NED (m), body FRD = camera frame, quaternions ``[w, x, y, z]`` body -> NED, stamps in seconds of the
autopilot's clock (MAVLink ``time_boot_ms``), pixels ``(u, v)`` = (column, row) of the camera image.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

import numpy as np

from companion.estimation.pose import Pose
from companion.perception.blades import BladeModel
from companion.perception.detector.infer import Detection
from companion.perception.still_rotor import StillRotor
from companion.perception.tracker import TrackState
from companion.control.types import ControlOutput


@dataclass(frozen=True)
class VehicleSnapshot:
    """The vehicle as the mission sees it at one telemetry sample."""

    pose: Pose
    armed: bool
    mode: str
    offboard: bool  # the autopilot is in OFFBOARD (PX4) / GUIDED (ArduPilot): our setpoints fly it
    link_ok: bool
    accel_frd_mps2: np.ndarray | None = None  # specific force, where streamed (hover-thrust estimate)


class PerceptionMode(str, enum.Enum):
    OFF = "off"
    DETECT = "detect"  # detector on every frame, the target chosen, its top point in the box
    TRACK = "track"  # Canny + LK tracker on every frame, detector re-seeds; the top point in the tracked box
    MOTION = "motion"  # detector and frame differencing (eq. 7) in the rotor's box; with a blade model, the upper
    #                    blade tip measured on the frames near the 'Mercedes' orientation
    TIP = "tip"  # no detector: the upper blade tip on the frames near 'Mercedes', looked for where the measured tip
    #              (top_ned_m) and hub (hub_ned_m) project at the frame's pose
    STILL = "still"  # detector, and in the target's box a still rotor's hub, tips and blade length from its lines;
    #                  top_uv: the tip it would have with a blade straight up
    STILL_TIP = "still_tip"  # no detector: a still rotor's highest tip, looked for where it (top_ned_m) projects,
    #                          its blade running towards where the hub (hub_ned_m) projects


@dataclass(frozen=True)
class PerceptionRequest:
    """What the mission wants from the perception worker (it reads the newest request before each frame)."""

    mode: PerceptionMode = PerceptionMode.OFF
    target_class: str = "electric_tower"
    bearing_hint_rad: float | None = None  # several of the class in view: the one nearest this bearing
    prefer_uv: tuple[float, float] | None = None  # ... or, once chosen, the one nearest this pixel
    min_confidence: float = 0.4
    redetect_frames: int = 6  # TRACK: a detector re-seed every this many frames
    # the measured top (world NED) once the camera rises above it: edges in the horizon's band are not the top's,
    # and no top is given while the top's predicted row lies in that band
    top_ned_m: tuple[float, float, float] | None = None
    # with top_ned_m: only edges within this many pixels of its projection can be the top (a tree behind it, seen
    # from above, is not)
    top_gate_px: float | None = None
    epoch: int = 0  # bumped to restart the tracker from the next detection
    crops: bool = False  # DETECT: the target's 32x32 crop with each frame (the blade period from its appearance)
    motion_box: tuple[float, float, float, float] | None = None  # MOTION: eq. (7) in this box (else the target's)
    blade_model: BladeModel | None = None  # MOTION: the tip is measured on frames this model puts near 'Mercedes'
    mercedes_window_deg: float = 4.0  # ... within this angle of a blade straight up
    hub_ned_m: tuple[float, float, float] | None = None  # TIP: the rotor's hub (world NED)


@dataclass(frozen=True)
class MotionSample:
    """One frame of eq. (7): the frames differenced (stamps, s), the hysteresis decision, the share of the box that
    moved, and the moving pixels ``(u, v)`` (int16, N x 2) of the raw mask for the blade fit (eq. 8)."""

    t0_s: float
    t1_s: float
    rotating: bool
    moving_fraction: float
    points_uv: np.ndarray


@dataclass(frozen=True)
class FramePerception:
    """What perception made of one frame. ``pose``: the vehicle at the frame's stamp (None when telemetry does not
    cover it); ``target``: the chosen detection of the requested class; ``top_uv``: the upper contour point in the
    target's box (px, row refined to sub-pixel); ``track``: the tracker's output in TRACK mode."""

    stamp_s: float
    seq: int
    pose: Pose | None
    detections: tuple[Detection, ...] = ()
    target: Detection | None = None
    top_uv: tuple[float, float] | None = None
    track: TrackState | None = None
    perception_ms: float = math.nan
    epoch: int = 0
    crop: np.ndarray | None = None  # the target's 32x32 RGB crop (request.crops)
    motion: MotionSample | None = None  # MOTION mode
    still: StillRotor | None = None  # STILL mode


class Severity(str, enum.Enum):
    """MAVLink's MAV_SEVERITY names (0 emergency .. 7 debug)."""

    EMERGENCY = "emergency"
    ALERT = "alert"
    CRITICAL = "critical"
    ERROR = "error"
    WARNING = "warning"
    NOTICE = "notice"
    INFO = "info"
    DEBUG = "debug"


@dataclass(frozen=True)
class MissionEvent:
    kind: str  # step_started, step_done, timeout, fallback, fault, fault_cleared, abort, measurement, report
    step: str
    severity: Severity
    detail: str
    fault: str = ""  # fault / fault_cleared: which one (FAULTS)


FAULTS = {  # fault name -> whether it lasts until a fault_cleared event (else it is one occurrence)
    "camera": True,  # no good frame for safety.camera_lost_s: the mission holds
    "offboard": True,  # the pilot or a failsafe took the vehicle out of OFFBOARD/GUIDED
    "setpoint_clipped": False,  # a setpoint outside the safety envelope was clipped to it
    "ekf_reset": False,  # the target EKF reset and re-initialised from the measured depth
    "controller": False,  # the path-following controller fell back to a hold
}


class MissionAction(str, enum.Enum):
    """A one-off request to the runtime, which owns the bridge's blocking commands."""

    NONE = "none"
    HOLD = "hold"  # autopilot hold mode (the setpoint stream stops)
    LAND = "land"
    RETURN = "return"


@dataclass(frozen=True)
class TargetEstimate:
    """The target as measured so far. ``height_m``: top above the ground at home's altitude; ``depth_m``:
    longitudinal distance from the camera at the measurement pose (eq. 4); ``ekf_*``: the EKF's top point."""

    target_class: str
    height_m: float = math.nan
    depth_m: float = math.nan
    top_ned_m: np.ndarray | None = None  # the top point from height and depth (world NED)
    ekf_initialised: bool = False
    ekf_pos_ned_m: np.ndarray | None = None
    ekf_cov_ned_m2: np.ndarray | None = None
    ekf_x_c_m: np.ndarray | None = None  # the EKF's state: the top point in the camera frame
    ekf_reason: str = "not_initialised"


@dataclass(frozen=True)
class RowSighting:
    """The target's top seen from one settled pose (medians over the frames taken there)."""

    stamp_s: float
    alt_m: float  # the autopilot's altitude above home (m)
    row_px: float  # the top's row above the centre row in the levelled image (px)


@dataclass(frozen=True)
class HeightMeasurement:
    """Height and depth of the top from its rows at different altitudes on one vertical line (eq. 4). ``climb``:
    from the approach stop to the climb's end, a line fit of row against altitude over every frame of the climb
    (``frames`` of them; the two sightings alone when the fit has too few frames or disagrees); ``refine``: the
    two sightings at the stand-off and above it. ``used``: the report's height comes from it (the mean of both
    when the stand-off's agrees with the climb's within 10 %)."""

    step: str
    height_m: float
    depth_m: float
    low: RowSighting
    high: RowSighting
    used: bool = True
    frames: int = 2  # frames the height came from: the rows fit over the whole climb, or the two sightings


@dataclass(frozen=True)
class MissionReport:
    target_class: str
    success: bool
    reason: str
    estimate: TargetEstimate
    standoff_m: float
    final_pos_ned_m: np.ndarray | None
    times_s: dict[str, float]
    detections: int
    calibrated_pose: dict[str, float] | None = None
    measurements: tuple[HeightMeasurement, ...] = ()
    turbine: dict | None = None  # the wind turbine's steps: active inference, blade fit, lambda, servoing


@dataclass(frozen=True)
class MissionOutput:
    """One mission step's output. ``setpoint``: the controller output to stream (None = keep the last one)."""

    step: str
    setpoint: ControlOutput | None = None
    perception: PerceptionRequest = PerceptionRequest()
    events: tuple[MissionEvent, ...] = ()
    action: MissionAction = MissionAction.NONE
    estimate: TargetEstimate | None = None  # set when it changed this step
    report: MissionReport | None = None
    done: bool = False
    extra: dict = field(default_factory=dict)
