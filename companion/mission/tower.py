"""The electric-tower measurement as a state machine (paper sections II-III; docs/architecture.md).

Steps: ``hover`` (the calibrated hover pose) -> ``detect`` (a yaw ``scan`` when nothing is in view) -> ``align``
(eq. 6) -> ``approach`` (planar, step doubling, box-size stop rule) -> ``measure`` (the top point's row at the
stop) -> ``climb`` (until the top point sits on the centre row) -> ``final_approach`` (trajectory QP, path
following, tracker -> EKF) -> ``standoff`` (hold) -> ``refine`` (the top's row at the stand-off and a few metres
lower: the height again at close range) -> ``done`` (report); any step may end in ``abort``.

:meth:`TowerMission.step` takes the vehicle's state at one telemetry sample and the newest perception result (None
when no frame arrived since the last call) and returns the setpoint, the perception it wants, events, and at the end
a report and a one-off action (hold, land, return) for the runtime. Time is the autopilot's clock (the samples'
stamps). Nothing here reads simulator truth.

Rules (numbers in configs/mission/default.yaml):
- A position step is flown as a carrot that moves towards its goal at the mission's speed limit; it counts as
  reached when position, speed, yaw and tilt stay inside the ``settle`` tolerances for ``settle.hold_s``; only frames
  stamped after that are looked at.
- Approach stop: the target's box is at least ``stop_height_share`` of the image height, or its top within
  ``top_margin_px`` of the image's top row (the whole target must stay in view for the height measurement). Each
  step doubles the last, up to ``max_step_m``, and covers at most ``overshoot_margin`` of the distance left to the
  stop, predicted from the box growth of the last two steps (``h x`` is constant: ``x2 = h1 (s2 - s1) / (h2 - h1)``).
- Climb: rows are compared in the levelled image (:func:`~companion.estimation.geometry.level_pixel`). After the
  first step the rate ``lambda`` (px per metre, eq. 9) is measured, and each step is the lesser of the doubled step
  and the rest predicted from the current row (eq. 11); the climb ends within ``climb.tolerance_px`` of the centre
  row. Height and depth come from the rows at the approach stop and at the climb's end
  (:func:`~companion.estimation.geometry.height_and_depth_from_two_rows`): the altitude there corrected by the
  residual row at the measured depth.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from companion.control.follower import PathFollower
from companion.control.types import ControlOutput, OutputMode
from companion.estimation.camera_model import PinholeCamera
from companion.estimation.ekf import TargetEKF
from companion.estimation.geometry import (camera_from_world, depth_sigma_from_two_rows, height_and_depth_from_rows,
                                          height_and_depth_from_two_rows, level_pixel,
                                          longitudinal_of_point_ahead, yaw_to_target)
from companion.frames import wrap_pi
from companion.mission.safety import bound_setpoint, hold_output
from companion.mission.types import (FramePerception, HeightMeasurement, MissionAction, MissionEvent, MissionOutput,
                                     MissionReport, PerceptionMode, PerceptionRequest, RowSighting, Severity,
                                     TargetEstimate, VehicleSnapshot)
from companion.planning.planner import PlannerParams, plan_trajectory
from configs.mission import MissionConfig
from configs.perception import EkfConfig

ROWS_FIT_RADIUS_M = 0.5  # frames within this horizontal distance of the goal's vertical line enter the rows fit
ROWS_FIT_MIN_FRAMES = 20  # fewer frames with a top: the two sightings' height and depth
ROWS_FIT_AGREE = 0.05  # the fit's height and depth within this share of the two sightings', else the sightings'

STEPS = ("hover", "detect", "scan", "align", "approach", "measure", "climb", "final_approach", "standoff", "refine",
         "done", "abort")


@dataclass
class _Goal:
    """A position step: the goal, the carrot flown towards it, and when it was first seen reached."""

    pos_ned_m: np.ndarray
    yaw_rad: float
    carrot_ned_m: np.ndarray
    t_start_s: float
    settled_since_s: float = math.nan
    speed_mps: float | None = None  # the carrot's speed; None = the mission's (3/4 of the safety limit)


@dataclass
class _Sample:
    """One frame's measurement at a settled pose: the target box, its top (raw and levelled), the pose."""

    stamp_s: float
    u: float
    v: float
    w: float
    h: float
    top_uv: tuple[float, float] | None
    top_row_level_px: float  # cy - v of the top in the levelled image (px above the centre row); NaN without top
    u_level_px: float
    alt_m: float
    pos_ned_m: np.ndarray
    yaw_rad: float


def _sighting(got: list[_Sample]) -> RowSighting:
    """The medians of the frames' stamps, altitudes and levelled top rows (frames without a top row left out)."""
    with_row = [s for s in got if math.isfinite(s.top_row_level_px)]
    return RowSighting(float(np.median([s.stamp_s for s in with_row])), float(np.median([s.alt_m for s in with_row])),
                       float(np.median([s.top_row_level_px for s in with_row])))


@dataclass
class _Climb:
    dz_next_m: float
    last: tuple[float, float] | None = None  # (altitude, row) of the last settled step
    lam_px_per_m: float = math.nan
    iterations: int = 0
    lost: int = 0


@dataclass
class _Approach:
    step_next_m: float
    travelled_m: float = 0.0
    history: list[tuple[float, float, float]] = field(default_factory=list)  # (along-track s, box h, top row)
    lost: int = 0


class TowerMission:
    """The tower mission; see the module docstring. ``camera``: the intrinsics the frames carry."""

    AFTER_APPROACH = "measure"  # the step the approach stop leads to

    @property
    def standoff_m(self) -> float:
        """The final approach's horizontal distance to the measured top (m)."""
        return self.cfg.final.standoff_m

    @property
    def top_margin_px(self) -> float:
        """The approach stops when the box top comes this close to the image's top row (px)."""
        return self.cfg.approach.top_margin_px

    def _standoff_z_ned(self, top_ned_m: np.ndarray) -> float:
        """The stand-off's NED z: ``altitude_offset_m`` above the top (seen below the horizon, not on it)."""
        return float(top_ned_m[2]) - self.cfg.final.altitude_offset_m

    def _ekf_uv(self, fp: FramePerception) -> np.ndarray | None:
        """The EKF's measurement in a frame: the top point of a tracked box (TRACK) or of the detection (DETECT)."""
        if fp.track is not None:
            return fp.top_uv if fp.track.status == "tracking" else None
        return fp.top_uv if fp.target is not None else None

    def __init__(self, cfg: MissionConfig, camera: PinholeCamera, planner: PlannerParams, follower: PathFollower,
                 ekf_cfg: EkfConfig) -> None:
        self.cfg = cfg
        self.cam = camera
        self.planner = planner
        self.follower = follower
        self.ekf = TargetEKF(camera, ekf_cfg)
        self.step_name = "hover"
        self.t_step_s = math.nan
        self.t_start_s = math.nan
        self.times_s: dict[str, float] = {}
        self._goal: _Goal | None = None
        self._samples: list[_Sample] = []
        self._events: list[MissionEvent] = []
        self._req = PerceptionRequest(PerceptionMode.OFF, cfg.target, min_confidence=cfg.detect.min_confidence,
                                      redetect_frames=cfg.final.track_redetect_frames)
        self._last_frame_s = math.nan
        self._camera_fault = False
        self._detect_tries = 0
        self._scan_yaw_rad = 0.0
        self._scanned_rad = 0.0
        self._align_iter = 0
        self._approach = _Approach(cfg.approach.first_step_m)
        self._climb = _Climb(cfg.climb.first_step_m)
        self._measure0: RowSighting | None = None  # the top seen at the approach stop
        self._depth_sigma_m = math.nan  # std of the climb's depth (m): the EKF's initial std along the ray
        self._measurements: list[HeightMeasurement] = []
        self._rows: list[tuple[float, float]] = []  # (altitude m, levelled top row px) of the current measurement
        self.estimate = TargetEstimate(cfg.target)
        self._estimate_changed = False
        self._report: MissionReport | None = None
        self._action = MissionAction.NONE
        self._ekf_last_s = math.nan
        self._standoff_since_s = math.nan
        self._heading_rad = math.radians(cfg.hover.heading_deg)
        self._calibrated_pose: dict[str, float] | None = None
        self.n_detections = 0
        self._last_setpoint: ControlOutput | None = None

    # ------------------------------------------------------------------ helpers
    def _event(self, kind: str, severity: Severity, detail: str, fault: str = "") -> None:
        self._events.append(MissionEvent(kind, self.step_name, severity, detail, fault))

    def _enter(self, name: str, t_s: float, detail: str = "") -> None:
        if self.step_name != name:
            if math.isfinite(self.t_step_s):
                self.times_s[self.step_name] = self.times_s.get(self.step_name, 0.0) + (t_s - self.t_step_s)
            self._event("step_done", Severity.INFO, f"{self.step_name} done" + (f": {detail}" if detail else ""))
        self.step_name = name
        self.t_step_s = t_s
        self._samples = []
        if name == "measure":  # the climb's height measurement starts: the rows fit starts afresh
            self._rows = []
        self._event("step_started", Severity.INFO, name)

    def _goto(self, pos_ned_m: np.ndarray, yaw_rad: float, t_s: float, from_ned_m: np.ndarray,
              speed_mps: float | None = None) -> None:
        carrot = self._goal.carrot_ned_m.copy() if self._goal is not None else np.array(from_ned_m, dtype=float)
        self._goal = _Goal(np.array(pos_ned_m, dtype=float), wrap_pi(yaw_rad), carrot, t_s, speed_mps=speed_mps)
        self._samples = []

    def _carrot_output(self, pose, dt_s: float) -> ControlOutput:
        """Move the carrot towards the goal at the speed limit; output it with its velocity as feed-forward."""
        g = self._goal
        assert g is not None
        d = g.pos_ned_m - g.carrot_ned_m
        dist = float(np.linalg.norm(d))
        v = self.cfg.safety.max_speed_mps * 0.75 if g.speed_mps is None else min(g.speed_mps,
                                                                                  self.cfg.safety.max_speed_mps)
        stepm = v * max(0.0, min(dt_s, 0.1))
        if dist <= stepm or dist < 1e-6:
            g.carrot_ned_m = g.pos_ned_m.copy()
            vel = np.zeros(3)
        else:
            g.carrot_ned_m = g.carrot_ned_m + d / dist * stepm
            vel = d / dist * v
        return ControlOutput(OutputMode.POSITION, pos_ned_m=g.carrot_ned_m.copy(), vel_ned_mps=vel,
                             yaw_rad=g.yaw_rad, yawspeed_radps=math.nan)

    def _settled(self, vs: VehicleSnapshot) -> bool:
        """The goal is reached and held for ``settle.hold_s`` (updates the goal's settled time)."""
        g, c, p = self._goal, self.cfg.settle, vs.pose
        if g is None:
            return False
        ok = (float(np.linalg.norm(p.pos_ned_m - g.pos_ned_m)) < c.position_m
              and float(np.linalg.norm(p.vel_ned_mps)) < c.speed_mps
              and abs(wrap_pi(p.yaw_rad - g.yaw_rad)) < math.radians(c.yaw_deg)
              and p.tilt_rad < math.radians(c.tilt_deg)
              and np.allclose(g.carrot_ned_m, g.pos_ned_m))
        if not ok:
            g.settled_since_s = math.nan
            return False
        if not math.isfinite(g.settled_since_s):
            g.settled_since_s = p.stamp_s
        return p.stamp_s - g.settled_since_s >= c.hold_s

    def _sample(self, fp: FramePerception) -> _Sample | None:
        """The target's measurement in a frame taken at a settled pose, or None without target or pose."""
        g = self._goal
        box = (fp.target.u, fp.target.v, fp.target.w, fp.target.h) if fp.target is not None else None
        if box is None and fp.track is not None and fp.track.status == "tracking":
            box = fp.track.box  # TRACK mode between the detector's re-seeds: the tracked box
        if fp.pose is None or box is None or g is None or not math.isfinite(g.settled_since_s) \
                or fp.stamp_s < g.settled_since_s:
            return None
        cam, R = self.cam, fp.pose.R
        u_l, _ = level_pixel(box[:2], R, cam.cx, cam.cy, cam.fx, cam.fy)
        return _Sample(fp.stamp_s, *(float(b) for b in box), fp.top_uv, self._top_row(fp), u_l,
                       fp.pose.altitude_m, fp.pose.pos_ned_m.copy(), fp.pose.yaw_rad)

    def _gate_top(self, fp: FramePerception | None) -> FramePerception | None:
        """The frame as the mission uses it: once the top is measured, its top point is left out (None) where it lies
        farther than ``final.top_gate_px`` from the measured top's projection at the frame's pose: the upper
        contour point then belongs to another contour (another part of the structure, something behind it)."""
        top = self.estimate.top_ned_m
        if fp is None or fp.top_uv is None or top is None or fp.pose is None:
            return fp
        uv = fp.top_uv
        p, in_front = self.cam.project(camera_from_world(top, fp.pose.pos_ned_m, fp.pose.R))
        if bool(in_front) and float(np.hypot(uv[0] - p[0], uv[1] - p[1])) <= self.cfg.final.top_gate_px:
            return fp
        return dataclasses.replace(fp, top_uv=None)

    def _top_row(self, fp: FramePerception) -> float:
        """The top's row above the centre row in the levelled image (px); NaN without a top or a pose."""
        uv = fp.top_uv
        if uv is None or fp.pose is None:
            return math.nan
        cam = self.cam
        return cam.cy - level_pixel(uv, fp.pose.R, cam.cx, cam.cy, cam.fx, cam.fy)[1]

    def _track_rows(self, fp: FramePerception | None) -> None:
        """Every frame's (altitude, top row) on the vertical line of the current goal, for the rows fit."""
        if fp is None or fp.pose is None or self._goal is None:
            return
        if float(np.linalg.norm(fp.pose.pos_ned_m[:2] - self._goal.pos_ned_m[:2])) > ROWS_FIT_RADIUS_M:
            return
        row = self._top_row(fp)
        if math.isfinite(row):
            self._rows.append((fp.pose.altitude_m, row))

    def _fit_height(self, H2: float, x2: float) -> tuple[float, float, int]:
        """The climb's height and depth from the rows fit over its frames, when it agrees with
        the two sightings' (H2, x2) within ROWS_FIT_AGREE; else (H2, x2) and a fallback event. Returns
        (H, x, frames used; 2 for the two sightings)."""
        if len(self._rows) < ROWS_FIT_MIN_FRAMES:
            return H2, x2, 2
        a, r = np.array(self._rows).T
        H, x, n = height_and_depth_from_rows(a, r, self.cam.fy)
        if n >= ROWS_FIT_MIN_FRAMES and abs(H - H2) <= ROWS_FIT_AGREE * H2 and abs(x - x2) <= ROWS_FIT_AGREE * x2:
            return H, x, n
        self._event("fallback", Severity.NOTICE, f"climb: the rows fit over {len(self._rows)} frames gives "
                    f"{H:.2f} m at {x:.2f} m ({n} used), the two sightings {H2:.2f} m at {x2:.2f} m: keeping these")
        return H2, x2, 2

    def _collect(self, vs: VehicleSnapshot, fp: FramePerception | None, n: int) -> list[_Sample] | None:
        """Samples of ``n`` frames after settling (None until there are ``n`` frames; frames without the target
        count towards ``n`` but give no sample)."""
        if fp is None or not self._settled(vs):
            return None
        if fp.pose is None or self._goal is None or fp.stamp_s < self._goal.settled_since_s:
            return None
        s = self._sample(fp)
        self._samples.append(s)  # type: ignore[arg-type]  # None marks a frame without the target
        if len(self._samples) < n:
            return None
        got = [x for x in self._samples if x is not None]
        self._samples = []
        return got

    def _abort(self, t_s: float, reason: str) -> None:
        self._event("abort", Severity.ERROR, reason)
        self._finish(t_s, False, reason, self.cfg.on_abort)
        self.step_name = "abort"

    def _finish(self, t_s: float, success: bool, reason: str, end: str) -> None:
        if math.isfinite(self.t_step_s):
            self.times_s[self.step_name] = self.times_s.get(self.step_name, 0.0) + (t_s - self.t_step_s)
        self.times_s["total"] = t_s - self.t_start_s if math.isfinite(self.t_start_s) else 0.0
        self._report = MissionReport(self.cfg.target, success, reason, self.estimate, self.standoff_m,
                                     self._last_pos.copy() if self._last_pos is not None else None,
                                     dict(self.times_s), self.n_detections, self._calibrated_pose,
                                     tuple(self._measurements))
        self._action = {"hold": MissionAction.HOLD, "land": MissionAction.LAND,
                        "return": MissionAction.RETURN}[end]
        self._event("report", Severity.NOTICE if success else Severity.WARNING,
                    f"{'success' if success else 'failed'}: {reason}")
        self.step_name = "done"
        self.t_step_s = t_s

    def _step_timed_out(self, t_s: float, limit_s: float) -> bool:
        return math.isfinite(self.t_step_s) and t_s - self.t_step_s > limit_s

    def link_restored(self, vs: VehicleSnapshot, gap_s: float) -> None:
        """The runtime paused the mission while telemetry was lost (it streamed a hold of the last known position) and
        has read the vehicle's state again: ``vs``. ``gap_s``: how far the autopilot's clock advanced meanwhile (0 for
        an autopilot that was stopped itself). ``safety.on_link_restored`` says what follows: ``abort`` (the
        ``on_abort`` action), or ``resume``: the step goes on from where the vehicle is, its timeout paused for the
        gap; the position step's carrot starts again at the vehicle (no jump to where it was heading), the settled
        frames are collected afresh, a final approach is planned again from here (its trajectory's clock went on
        without it) and the EKF's next frame predicts over no time (the vehicle held still, or the frame's pose says
        where it went). A pilot's mode change meanwhile is seen by the next :meth:`step`."""
        t = vs.pose.stamp_s
        if self.step_name in ("done", "abort"):
            return
        if self.cfg.safety.on_link_restored == "abort":
            self._abort(t, f"telemetry was lost ({gap_s:.1f} s of autopilot time): aborting as configured")
            return
        if math.isfinite(self.t_step_s):
            self.t_step_s += max(gap_s, 0.0)
        if math.isfinite(self._last_frame_s):
            self._last_frame_s = t
        self._last_t = t
        self._samples = []
        self._standoff_since_s = math.nan
        self._ekf_last_s = math.nan
        if self._goal is not None:
            self._goal.carrot_ned_m = vs.pose.pos_ned_m.copy()
            self._goal.settled_since_s = math.nan
        elif self.step_name == "final_approach":
            self._plan_final(vs, t)
        self._event("resumed", Severity.NOTICE, f"telemetry back after {gap_s:.1f} s of autopilot time: {self.step_name} "
                    f"resumed from {np.round(vs.pose.pos_ned_m, 1).tolist()}")

    # ------------------------------------------------------------------ the step
    _last_pos: np.ndarray | None = None
    _last_t: float = math.nan

    def step(self, vs: VehicleSnapshot, fp: FramePerception | None) -> MissionOutput:
        """Advance the mission by one telemetry sample (and the newest frame's perception, if any)."""
        fp = self._gate_top(fp)
        t = vs.pose.stamp_s
        dt = t - self._last_t if math.isfinite(self._last_t) else 0.02
        self._last_t = t
        self._last_pos = vs.pose.pos_ned_m.copy()
        if not math.isfinite(self.t_start_s):
            self.t_start_s = t
            self.t_step_s = t
            self._event("step_started", Severity.INFO, "hover")
        if fp is not None and fp.epoch == self._req.epoch:
            self._last_frame_s = t
            self.n_detections += int(fp.target is not None)
        setpoint: ControlOutput | None = None
        if self.step_name not in ("done", "abort"):
            if not vs.offboard or not vs.armed:
                # the pilot (or a failsafe) took the vehicle: never fight it, stop here without any command
                self._event("fault", Severity.WARNING, f"left offboard control (mode {vs.mode}, "
                            f"{'armed' if vs.armed else 'disarmed'}): the mission stops", "offboard")
                self._finish(t, False, f"offboard control lost (mode {vs.mode})", "hold")
                self._action = MissionAction.NONE
            else:
                setpoint = self._run(vs, fp, t, dt)
        if setpoint is not None:
            setpoint, clipped = bound_setpoint(setpoint, self.cfg.safety, vs.pose.pos_ned_m)
            if clipped and (self._last_setpoint is None or clipped != getattr(self, "_last_clipped", None)):
                self._event("fault", Severity.WARNING, f"setpoint clipped: {', '.join(clipped)}", "setpoint_clipped")
            self._last_clipped = clipped
            self._last_setpoint = setpoint
        ev, self._events = tuple(self._events), []
        est = self.estimate if self._estimate_changed else None
        self._estimate_changed = False
        rep, self._report = self._report, None
        act, self._action = self._action, MissionAction.NONE
        return MissionOutput(self.step_name, setpoint, self._req, ev, act, est, rep,
                             done=self.step_name in ("done", "abort"))

    def _needs_frames(self) -> bool:
        return self.step_name in ("detect", "scan", "align", "approach", "measure", "climb", "final_approach",
                                  "standoff", "refine")

    def _run(self, vs: VehicleSnapshot, fp: FramePerception | None, t: float, dt: float) -> ControlOutput:
        cfg = self.cfg
        p = vs.pose
        if fp is not None and fp.epoch != self._req.epoch:
            fp = None  # made for an older request
        # camera watchdog: hold in place while frames are missing, abort when they stay away
        if self._needs_frames() and math.isfinite(self._last_frame_s):
            gap = t - self._last_frame_s
            if gap > cfg.safety.camera_abort_s:
                self._abort(t, f"no camera frame for {gap:.1f} s")
                return hold_output(p.pos_ned_m, p.yaw_rad)
            if gap > cfg.safety.camera_lost_s:
                if not self._camera_fault:
                    self._camera_fault = True
                    self._event("fault", Severity.WARNING, f"no camera frame for {gap:.1f} s: holding", "camera")
                    if self._goal is not None:
                        if self.step_name == "approach":  # the step ends at the carrot: count only that far
                            self._approach.travelled_m -= float(np.linalg.norm(self._goal.pos_ned_m
                                                                               - self._goal.carrot_ned_m))
                        self._goto(self._goal.carrot_ned_m, self._goal.yaw_rad, t, p.pos_ned_m)
                self.t_step_s += dt  # the step's timeout pauses while the camera is away
                return self._carrot_output(p, dt) if self._goal is not None else hold_output(p.pos_ned_m, p.yaw_rad)
            if self._camera_fault:
                self._camera_fault = False
                self._event("fault_cleared", Severity.NOTICE, "camera frames are back", "camera")
        elif self._needs_frames() and not math.isfinite(self._last_frame_s):
            self._last_frame_s = t  # the watchdog starts with the first step that needs frames
        if self.step_name in ("measure", "climb"):
            self._track_rows(fp)
        handler = getattr(self, f"_on_{self.step_name}")
        out = handler(vs, fp, t)
        if out is not None:
            return out
        if self._goal is not None:
            return self._carrot_output(p, dt)
        return hold_output(p.pos_ned_m, p.yaw_rad)

    # ------------------------------------------------------------------ steps
    def _on_hover(self, vs, fp, t):
        c = self.cfg.hover
        p = vs.pose
        if self._goal is None:
            goal = np.array([p.pos_ned_m[0], p.pos_ned_m[1], -c.altitude_m])
            self._goto(goal, self._heading_rad, t, p.pos_ned_m)
        if self._settled(vs) and t - self._goal.settled_since_s >= c.settle_s:
            self._calibrated_pose = {"north_m": float(p.pos_ned_m[0]), "east_m": float(p.pos_ned_m[1]),
                                     "altitude_m": p.altitude_m, "yaw_deg": math.degrees(p.yaw_rad)}
            self._req = dataclasses.replace(self._req, mode=PerceptionMode.DETECT, epoch=self._req.epoch + 1,
                                            bearing_hint_rad=(math.radians(self.cfg.detect.bearing_hint_deg)
                                                              if self.cfg.detect.bearing_hint_deg is not None
                                                              else None))
            self._goal.settled_since_s = p.stamp_s - self.cfg.settle.hold_s  # already settled: frames count now
            self._enter("detect", t)
        elif self._step_timed_out(t, c.timeout_s):
            self._abort(t, f"the calibrated hover was not reached in {c.timeout_s:.0f} s")
        return None

    def _on_detect(self, vs, fp, t):
        d = self.cfg.detect
        got = self._collect(vs, fp, d.frames)
        if got is not None:
            if len(got) >= d.min_hits:
                u = float(np.median([s.u for s in got]))
                v = float(np.median([s.v for s in got]))
                self._req = dataclasses.replace(self._req, prefer_uv=(u, v))
                self._event("measurement", Severity.INFO, f"{self.cfg.target} at ({u:.0f}, {v:.0f}) px in "
                            f"{len(got)}/{d.frames} frames")
                self._align_iter = 0
                self._enter("align", t)
                self._align_from(got, vs, t)
                return None
            self._detect_tries += 1
        if self._step_timed_out(t, d.timeout_s) or self._detect_tries > d.retries:
            self._detect_tries = 0
            self._scanned_rad = 0.0
            self._event("fallback", Severity.NOTICE, f"no {self.cfg.target} in view: yaw scan")
            self._enter("scan", t)
            self._scan_next(vs, t)
        return None

    def _scan_next(self, vs, t):
        step = math.radians(self.cfg.detect.scan_step_deg)
        self._scanned_rad += step
        if self._scanned_rad > 2 * math.pi + 1e-6:
            self._abort(t, f"no {self.cfg.target} found in a full yaw scan")
            return
        g = self._goal.pos_ned_m if self._goal is not None else vs.pose.pos_ned_m
        self._goto(g, self._goal.yaw_rad + step if self._goal else vs.pose.yaw_rad + step, t, vs.pose.pos_ned_m)

    def _on_scan(self, vs, fp, t):
        d = self.cfg.detect
        got = self._collect(vs, fp, d.frames)
        if got is not None:
            if len(got) >= d.min_hits:
                self._req = dataclasses.replace(self._req, prefer_uv=(float(np.median([s.u for s in got])),
                                                                      float(np.median([s.v for s in got]))))
                self._align_iter = 0
                self._enter("align", t, "found in the scan")
                self._align_from(got, vs, t)
            else:
                self._scan_next(vs, t)
        elif self._goal is not None and self._step_timed_out(t, self.cfg.settle.step_timeout_s * 8):
            self._abort(t, "the yaw scan did not finish")
        return None

    def _align_from(self, got: list[_Sample], vs, t) -> None:
        """Eq. (6): turn by the target's angle off the optical axis (levelled) from the frames' headings."""
        cam = self.cam
        yaw = float(np.median([s.yaw_rad + math.atan((s.u_level_px - cam.cx) / cam.fx) for s in got]))
        self._heading_rad = wrap_pi(yaw)
        self._goto(self._goal.pos_ned_m, yaw, t, vs.pose.pos_ned_m)

    def _redetect_failed(self, t: float, what: str) -> bool:
        """Count a failed re-detection in the step; True (and aborted) after ``detect.retries``."""
        self._detect_tries += 1
        self._event("fallback", Severity.NOTICE, f"{what}: {self.cfg.target} not seen, looking again "
                    f"({self._detect_tries}/{self.cfg.detect.retries})")
        if self._detect_tries > self.cfg.detect.retries:
            self._abort(t, f"{self.cfg.target} lost during {self.step_name}")
            return True
        return False

    def _on_align(self, vs, fp, t):
        c, d = self.cfg.align, self.cfg.detect
        got = self._collect(vs, fp, d.frames)
        if got is not None:
            if len(got) < d.min_hits:
                self._redetect_failed(t, "align")
                return None
            self._detect_tries = 0
            off = float(np.median([s.u_level_px for s in got])) - self.cam.cx
            self._req = dataclasses.replace(self._req, prefer_uv=(float(np.median([s.u for s in got])),
                                                                  float(np.median([s.v for s in got]))))
            self._align_iter += 1
            if abs(off) <= c.tolerance_px or self._align_iter >= c.max_iterations:
                self._enter("approach", t, f"{off:+.1f} px off the centre column")
                self._approach = _Approach(self.cfg.approach.first_step_m)
                self._approach_decide(got, vs, t)
            else:
                self._align_from(got, vs, t)
        elif self._goal is not None and self._step_timed_out(t, self.cfg.settle.step_timeout_s * c.max_iterations):
            self._abort(t, "alignment did not settle")
        return None

    def _approach_decide(self, got: list[_Sample], vs, t) -> None:
        """Stop rule, else the next doubled step bounded by the predicted distance to the stop."""
        a, cam = self.cfg.approach, self.cam
        st = self._approach
        h = float(np.median([s.h for s in got]))
        top_v = float(np.median([s.v - s.h / 2 for s in got]))
        hd = np.array([math.cos(self._heading_rad), math.sin(self._heading_rad), 0.0])
        s_along = st.travelled_m
        st.history.append((s_along, h, top_v))
        h_stop = a.stop_height_share * cam.height
        if h >= h_stop or top_v <= self.top_margin_px:
            self._event("measurement", Severity.INFO, f"approach stop: box {h:.0f} px tall (stop at {h_stop:.0f}), "
                        f"top at row {top_v:.0f}, after {st.travelled_m:.1f} m")
            self._enter(self.AFTER_APPROACH, t)  # the goal stays: the vehicle is settled on it
            return
        step = min(st.step_next_m, a.max_step_m)
        if len(st.history) >= 2:
            (s1, h1, t1), (s2, h2, t2) = st.history[-2], st.history[-1]
            if h2 > h1 + 0.5 and s2 > s1:
                x2 = h1 * (s2 - s1) / (h2 - h1)  # distance left to the target now (h x constant)
                x_stop = x2 * h2 / h_stop
                r1, r2 = cam.cy - t1, cam.cy - t2
                if r2 > r1 > 0:
                    x_stop = max(x_stop, x2 * r2 / (cam.cy - self.top_margin_px))  # the top reaches the margin
                left = x2 - x_stop
                if left > 0:
                    step = min(step, max(a.overshoot_margin * left, a.first_step_m))
        if st.travelled_m + step > a.max_distance_m:
            self._abort(t, f"approach longer than {a.max_distance_m:.0f} m without reaching the stop size")
            return
        st.travelled_m += step
        st.step_next_m = step * 2.0
        goal = self._goal.pos_ned_m + hd * step
        self._goto(goal, self._heading_rad, t, vs.pose.pos_ned_m)

    def _on_approach(self, vs, fp, t):
        d = self.cfg.detect
        got = self._collect(vs, fp, d.frames)
        if got is not None:
            if len(got) < d.min_hits:
                self._redetect_failed(t, "approach")
                return None
            self._detect_tries = 0
            self._req = dataclasses.replace(self._req, prefer_uv=(float(np.median([s.u for s in got])),
                                                                  float(np.median([s.v for s in got]))))
            off = float(np.median([s.u_level_px for s in got])) - self.cam.cx
            if abs(off) > self.cfg.align.tolerance_px:  # re-align (eq. 6) before the next step
                self._heading_rad = wrap_pi(float(np.median([s.yaw_rad for s in got])) + math.atan(off / self.cam.fx))
            self._approach_decide(got, vs, t)
        elif self._step_timed_out(t, self.cfg.settle.step_timeout_s * 10):
            self._abort(t, "approach timed out")
        return None

    def _on_measure(self, vs, fp, t):
        c = self.cfg.climb
        got = self._collect(vs, fp, c.measure_frames)
        if got is not None:
            rows = [s.top_row_level_px for s in got if math.isfinite(s.top_row_level_px)]
            if len(rows) < max(1, c.measure_frames // 2 + 1):
                self._redetect_failed(t, "measure")
                return None
            self._detect_tries = 0
            m0 = self._measure0 = _sighting(got)
            self._event("measurement", Severity.INFO, f"top {m0.row_px:.2f} px above the centre row at "
                        f"{m0.alt_m:.2f} m (box {float(np.median([s.h for s in got])):.0f} px)")
            self._climb = _Climb(c.first_step_m, last=(m0.alt_m, m0.row_px))
            self._enter("climb", t)
            self._climb_step(m0.row_px, m0.alt_m, vs, t)
        elif self._step_timed_out(t, self.cfg.settle.step_timeout_s):
            self._abort(t, "measurement at the approach stop timed out")
        return None

    def _climb_step(self, row: float, alt: float, vs, t) -> None:
        """Eq. (11) with the measured lambda: the next altitude step, bounded by the doubled step."""
        c, st = self.cfg.climb, self._climb
        if math.isfinite(st.lam_px_per_m) and st.lam_px_per_m > 0:
            rest = row / st.lam_px_per_m
            dz = math.copysign(min(abs(rest), st.dz_next_m), rest)
            if abs(dz) < c.min_step_m:
                dz = math.copysign(c.min_step_m, rest)
        else:
            dz = st.dz_next_m if row > 0 else -st.dz_next_m
        st.dz_next_m = min(st.dz_next_m * 2.0, c.max_step_m)
        st.iterations += 1
        goal = self._goal.pos_ned_m.copy()
        goal[2] -= dz
        if -goal[2] > self.cfg.safety.max_altitude_m:
            self._abort(t, f"the top lies above the altitude limit {self.cfg.safety.max_altitude_m:.0f} m")
            return
        self._goto(goal, self._heading_rad, t, vs.pose.pos_ned_m)

    def _on_climb(self, vs, fp, t):
        c, st = self.cfg.climb, self._climb
        got = self._collect(vs, fp, c.measure_frames)
        if got is not None:
            rows = [s.top_row_level_px for s in got if math.isfinite(s.top_row_level_px)]
            if len(rows) < max(1, c.measure_frames // 2 + 1):
                st.lost += 1
                self._event("fallback", Severity.NOTICE, f"climb: top point lost ({st.lost}/{self.cfg.detect.retries})"
                            ", looking again")
                if st.lost > self.cfg.detect.retries:
                    self._abort(t, "the top point was lost during the climb")
                return None
            st.lost = 0
            here = _sighting(got)
            row, alt = here.row_px, here.alt_m
            self._req = dataclasses.replace(self._req, prefer_uv=(float(np.median([s.u for s in got])),
                                                                  float(np.median([s.v for s in got]))))
            if st.last is not None and abs(alt - st.last[0]) > 0.05:
                lam = (st.last[1] - row) / (alt - st.last[0])  # eq. (9): rows per metre climbed
                if lam > 0:
                    st.lam_px_per_m = lam
            st.last = (alt, row)
            if abs(row) <= c.tolerance_px or st.iterations >= c.max_iterations:
                self._measure_height(here, vs, t)
                return None
            self._climb_step(row, alt, vs, t)
        elif self._step_timed_out(t, self.cfg.settle.step_timeout_s * c.max_iterations):
            self._abort(t, "climb timed out")
        return None

    def _measure_height(self, high: RowSighting, vs, t) -> None:
        low = self._measure0
        assert low is not None
        alt0, row0, alt1, row1 = low.alt_m, low.row_px, high.alt_m, high.row_px
        H, x = height_and_depth_from_two_rows(alt0, row0, alt1, row1, self.cam.fx)
        if not (math.isfinite(H) and math.isfinite(x) and 0.5 < x < self.ekf.cfg.max_depth_m and H > 0.0):
            self._abort(t, f"height from rows {row0:.1f}/{row1:.1f} px at {alt0:.2f}/{alt1:.2f} m is degenerate")
            return
        H, x, n_fit = self._fit_height(H, x)
        self._depth_sigma_m = depth_sigma_from_two_rows(x, alt1 - alt0, self.cam.fy, self.ekf.cfg.depth_row_sigma_px)
        hd = np.array([math.cos(self._heading_rad), math.sin(self._heading_rad)])
        top = np.array([*(np.asarray(self._goal.pos_ned_m[:2]) + hd * x), -H])
        self.estimate = TargetEstimate(self.cfg.target, height_m=H, depth_m=x, top_ned_m=top)
        self._measurements.append(HeightMeasurement("climb", H, x, low, high, frames=n_fit))
        self._estimate_changed = True
        self._event("measurement", Severity.NOTICE, f"height {H:.2f} m (altitude {alt1:.2f} m, residual "
                    f"{row1:+.2f} px; rows fit over {n_fit} frames), depth {x:.2f} m")
        self._enter("final_approach", t, f"height {H:.2f} m")
        # from here on the camera rises above the top and looks down on it, where the horizon lies just above it
        self._req = dataclasses.replace(self._req, mode=PerceptionMode.TRACK, epoch=self._req.epoch + 1,
                                        top_ned_m=tuple(float(c) for c in top), top_gate_px=self.cfg.final.top_gate_px)
        self._last_frame_s = t
        self._plan_final(vs, t)

    def _plan_final(self, vs, t) -> None:
        from companion.planning.faults import PlanningError

        p = vs.pose
        top = self.estimate.top_ned_m
        d = top[:2] - p.pos_ned_m[:2]
        dist = float(np.linalg.norm(d))
        goal = p.pos_ned_m.copy()
        keep = self.standoff_m + self.cfg.final.depth_margin * self.estimate.depth_m
        if dist > keep:
            goal[:2] = top[:2] - d / dist * keep
        goal[2] = self._standoff_z_ned(top)
        self._final_goal = goal
        via = 0.5 * (p.pos_ned_m + goal)
        if dist > 1e-6:  # to the side (right of the line of sight): motion across the ray makes depth observable
            via[:2] += np.array([-d[1], d[0]]) / dist * self.cfg.final.parallax_offset_m
        try:
            plan = plan_trajectory(np.stack([p.pos_ned_m, via, goal]), self.planner)
        except PlanningError as exc:
            self._event("fallback", Severity.NOTICE, f"no trajectory to the stand-off ({exc}): hold here")
            self._goto(p.pos_ned_m, self._heading_rad, t, p.pos_ned_m)
            self._enter("standoff", t)
            return
        self.follower.start(plan.trajectory, t)
        self._goal = None
        self._event("measurement", Severity.INFO, f"trajectory to the stand-off {dist - keep:.1f}"
                    f" m in {plan.trajectory.duration_s:.1f} s")

    def _ekf_step(self, fp: FramePerception | None) -> None:
        """Tracker -> EKF on each frame: predict with the frame's gyro and velocity, update with the top point."""
        if fp is None or fp.pose is None:
            return
        pose = fp.pose
        uv = self._ekf_uv(fp)
        if not self.ekf.initialised:
            if uv is None or self.estimate.top_ned_m is None:
                return
            x_c = camera_from_world(self.estimate.top_ned_m, pose.pos_ned_m, pose.R)
            if self.ekf.initialise(np.asarray(uv), float(x_c[0]), self._depth_sigma_m):
                self._ekf_last_s = fp.stamp_s
            return
        dt = fp.stamp_s - self._ekf_last_s if math.isfinite(self._ekf_last_s) else 0.0  # 0: after a link pause
        st = self.ekf.step(dt, pose.rates_frd_radps, pose.vel_ned_mps, pose.R,
                           np.asarray(uv) if uv is not None else None)
        self._ekf_last_s = fp.stamp_s
        if st.reset:
            self._event("fault", Severity.WARNING, f"EKF reset ({st.reason}); re-initialised from the measured depth",
                        "ekf_reset")
        self._ekf_to_estimate(pose)

    def _ekf_to_estimate(self, pose) -> None:
        """The EKF's top point (world, at ``pose``) into the estimate."""
        pw, Pw = self.ekf.world(pose.pos_ned_m, pose.R) if self.ekf.initialised else (None, None)
        self.estimate = dataclasses.replace(self.estimate, ekf_initialised=self.ekf.initialised, ekf_pos_ned_m=pw,
                                            ekf_cov_ned_m2=Pw, ekf_x_c_m=self.ekf.x_c_m if self.ekf.initialised
                                            else None, ekf_reason=self.ekf.last_reason)
        self._estimate_changed = True

    def _on_final_approach(self, vs, fp, t):
        self._ekf_step(fp)
        if self._goal is not None:  # no trajectory (planning failed): the hold is flown by the carrot
            return None
        p = vs.pose
        yaw = yaw_to_target(p.pos_ned_m, self.estimate.top_ned_m)  # eq. (2): keep the measured top in view
        out = self.follower.step(p, t, vs.accel_frd_mps2, yaw)
        if out.is_fault:
            self._event("fault", Severity.WARNING, f"controller fallback ({out.flags!r}): holding", "controller")
            self._goto(p.pos_ned_m, self._heading_rad, t, p.pos_ned_m)
            self._enter("standoff", t)
            return None
        if self.follower.finished(t):
            self._heading_rad = yaw
            self._goto(self._final_goal, yaw, t, p.pos_ned_m)
            self._goal.carrot_ned_m = self._final_goal.copy()
            self._enter("standoff", t)
            return None
        traj = self.follower.trajectory
        if self._step_timed_out(t, traj.duration_s + self.cfg.final.timeout_margin_s):
            self._abort(t, "final approach timed out")
        return out

    def _on_standoff(self, vs, fp, t):
        self._ekf_step(fp)
        if self._settled(vs):
            if not math.isfinite(self._standoff_since_s):
                self._standoff_since_s = t
            if t - self._standoff_since_s >= self.cfg.final.hold_s:
                if self.cfg.final.refine_dz_m > 0.0:
                    self._enter("refine", t)
                    self._refine = []  # perception stays in TRACK mode: the tracker and the EKF go on undisturbed
                    self._standoff_goal = self._goal.pos_ned_m.copy()
                else:
                    self._enter("done", t)
                    self._finish(t, True, "measured", self.cfg.end)
        elif self._step_timed_out(t, self.cfg.settle.step_timeout_s):
            self._finish(t, True, "measured (the stand-off hold did not settle)", self.cfg.end)
        return None

    def _on_refine(self, vs, fp, t):
        """At the stand-off: the top's row here and ``refine_dz_m`` higher (two rows, eq. 4, at close range, where a
        pixel is a third of what it was at the approach stop); the mission ends there. The EKF keeps updating: the
        vertical motion is parallax for its depth."""
        self._ekf_step(fp)
        if len(self._refine) < 2:
            n = self.cfg.final.refine_frames
            got = self._collect(vs, fp, n)
            if got is not None:
                rows = [s.top_row_level_px for s in got if math.isfinite(s.top_row_level_px)]
                if len(rows) < max(1, n // 2 + 1):
                    if self._redetect_failed(t, "refine"):
                        return None
                    return None
                self._refine.append(_sighting(got))
                if len(self._refine) == 1:  # up: above the top, clear of the structure (cross-arms hang below it)
                    goal = self._standoff_goal.copy()
                    goal[2] -= self.cfg.final.refine_dz_m
                    # slowly: every frame of the climb is a parallax measurement for the EKF's depth
                    self._goto(goal, self._heading_rad, t, vs.pose.pos_ned_m, self.cfg.final.refine_speed_mps)
                else:
                    low, high = self._refine  # at the stand-off, and above it
                    (a0, r0), (a1, r1) = (low.alt_m, low.row_px), (high.alt_m, high.row_px)
                    H, x = height_and_depth_from_two_rows(a0, r0, a1, r1, self.cam.fx)
                    self._fuse_standoff_depth(vs, H, x, a1 - a0)
                    # two sightings, no rows fit: the tracker's top moving with the ascent biased the fit (up to
                    # 0.4 m in 10 flights where the two sightings alone were within 0.05 m)
                    use = math.isfinite(H) and abs(H - self.estimate.height_m) < 0.1 * self.estimate.height_m
                    self._measurements.append(HeightMeasurement("refine", H, x, low, high, used=use))
                    if use:
                        # the two measurements' errors were alike (RMSE 0.13 and 0.14 m over 10 flights) and mostly
                        # independent (other ranges, other views): the report's height is their mean
                        H_climb = self.estimate.height_m
                        H_mean = 0.5 * (H_climb + H)
                        self._event("measurement", Severity.NOTICE, f"height at the stand-off {H:.2f} m (from "
                                    f"{r0:+.2f} px at {a0:.2f} m and {r1:+.2f} px at {a1:.2f} m), depth {x:.2f} m; "
                                    f"at the approach stop {H_climb:.2f} m; reported: their mean {H_mean:.2f} m")
                        self.estimate = dataclasses.replace(self.estimate, height_m=H_mean)
                        self._estimate_changed = True
                    else:
                        self._event("fallback", Severity.NOTICE, f"the stand-off rows give {H:.2f} m: keeping "
                                    f"{self.estimate.height_m:.2f} m")
                    # the mission ends up here: looking down on the top, not level with it, where the top point
                    # meets the horizon and the tracker's top is ambiguous (measured: the EKF's depth jumped 3 m)
                    self._enter("done", t)
                    self._finish(t, True, "measured", self.cfg.end)
        if self._step_timed_out(t, self.cfg.settle.step_timeout_s * 3) and self.step_name == "refine":
            self._finish(t, True, "measured (the stand-off refinement timed out)", self.cfg.end)
        return None

    def _fuse_standoff_depth(self, vs: VehicleSnapshot, H: float, x: float, dz_m: float) -> None:
        """The stand-off's depth (eq. 4, two sightings on one vertical line) is a measurement of the point the EKF
        tracks: fused into it as the top's longitudinal coordinate from the camera now, with the depth's
        standard deviation for ``depth_row_sigma_px`` of row error per sighting (0.36 m at 21 m, 8 m, 1.5 px).
        The EKF has seen the same climb frame by frame; the sightings add the settled, averaged rows at its ends.
        Measured (18 flights replayed, ``bench/ekf_replay.py``): the EKF's final error 0.75 % rms, at most 1.37 %."""
        if not (self.ekf.initialised and math.isfinite(H) and math.isfinite(x) and x > 0.0 and dz_m > 0.0):
            return
        z = longitudinal_of_point_ahead(vs.pose.pos_ned_m, vs.pose.R, self._heading_rad, x, H)
        sigma = depth_sigma_from_two_rows(x, dz_m, self.cam.fy, self.ekf.cfg.depth_row_sigma_px)
        before = float(self.ekf.x_c_m[0])
        st = self.ekf.update_longitudinal(z, sigma)
        if st.updated:
            self._event("measurement", Severity.INFO, f"EKF: the stand-off depth {z:.2f} +- {sigma:.2f} m fused, "
                        f"longitudinal {before:.2f} -> {float(self.ekf.x_c_m[0]):.2f} m")
            self._ekf_to_estimate(vs.pose)

    def _on_done(self, vs, fp, t):
        return None

    _on_abort = _on_done
