"""Per-frame perception for the mission: detector, target choice, the top point, the tracker.

One :class:`PerceptionPipeline` owns the detector and the tracker; the runtime calls :meth:`process` on the newest
frame with the mission's newest :class:`~companion.mission.types.PerceptionRequest`. No I/O and no clocks: the
time a frame took is measured by the caller.

Which one of several detections is the target (:func:`choose_target`): among detections of the requested class
at or above the requested confidence, with ``prefer_uv`` (the target chosen before, so a second tower never steals
the track) the largest by :func:`apparent_size` of the boxes over that pixel, or where none is, the one whose
centre is nearest it (a turbine far behind the target, whose small box lies over the growing target's old centre,
was taken once by the centre rule alone); without it, the one whose bearing is nearest ``bearing_hint_rad`` (configured); without
either, the tallest box as seen on the centre column (:func:`apparent_size`: the nearest of similar objects; a
box at the image's edge looks taller than it is), ties within a pixel by confidence.
"""

from __future__ import annotations

import math

import numpy as np

from companion.estimation.camera_model import PinholeCamera
from companion.estimation.pose import Pose
from companion.frames import wrap_pi
from companion.mission.types import FramePerception, MotionSample, PerceptionMode, PerceptionRequest
from companion.perception.active_perception_net import crop_box
from companion.perception.blades import blade_tip_point
from companion.perception.detector.infer import Detection, Detector
from companion.estimation.geometry import camera_from_world, level_pixels
from companion.perception.edges import masked_canny, refine_top_row, to_gray, upper_contour_point
from companion.perception.frame import CameraFrame
from companion.perception.motion import MotionDetector
from companion.perception.still_rotor import measure_still_rotor, upper_tip_point
from companion.perception.tracker import Tracker
from configs.perception import PerceptionConfig


TOP_SEARCH_GROWTH = 0.1  # share of the box height searched above its top for the peak
HORIZON_CLEAR_PX = 4.0  # a top predicted this close to the horizon's band may be in it: no top in that frame


def bearing_of(det: Detection, pose: Pose, cam: PinholeCamera) -> float:
    """World bearing (rad from north) of a detection's centre column, eq. (6) added to the heading at the frame."""
    return wrap_pi(pose.yaw_rad + math.atan((det.u - cam.cx) / cam.fx))


def choose_target(dets: list[Detection] | tuple[Detection, ...], req: PerceptionRequest, cam: PinholeCamera,
                  pose: Pose | None) -> Detection | None:
    """The target among ``dets`` (module docstring for the rule); None when none qualifies."""
    cand = [d for d in dets if d.name == req.target_class and d.confidence >= req.min_confidence]
    if not cand:
        return None
    if req.prefer_uv is not None:
        pu, pv = req.prefer_uv
        over = [d for d in cand if abs(d.u - pu) <= d.w / 2.0 and abs(d.v - pv) <= d.h / 2.0]
        if over:  # boxes over the target's last pixel: the nearest object there (one behind it is smaller)
            return max(over, key=lambda d: (round(apparent_size(d, cam)), d.confidence))
        return min(cand, key=lambda d: math.hypot(d.u - pu, d.v - pv))
    if req.bearing_hint_rad is not None and pose is not None:
        return min(cand, key=lambda d: abs(wrap_pi(bearing_of(d, pose, cam) - req.bearing_hint_rad)))
    return max(cand, key=lambda d: (round(apparent_size(d, cam)), d.confidence))


def apparent_size(det: Detection, cam: PinholeCamera) -> float:
    """The box's height as if it lay on the image's centre column (px): a pinhole magnifies an object off the axis
    by ``1 / cos(theta)`` (its depth along the axis is the distance times ``cos(theta)``), so ``h cos(theta)``
    follows the object's height over its distance and the largest is the nearest of similar objects."""
    return det.h * math.cos(math.atan((det.u - cam.cx) / cam.fx))


def horizon_row(cam: PinholeCamera, pose: Pose | None, margin_px: float = 2.0) -> float | None:
    """The image row where the horizon ahead lies at the frame's attitude (a point 10 km out at the camera's
    height), less ``margin_px``; below it the ground is the background. None without a pose."""
    if pose is None:
        return None
    yaw = pose.yaw_rad
    far = pose.pos_ned_m + 1.0e4 * np.array([math.cos(yaw), math.sin(yaw), 0.0])
    uv, front = cam.project(camera_from_world(far, pose.pos_ned_m, pose.R))
    return float(uv[1]) - margin_px if bool(front) else None


def horizon_band(cam: PinholeCamera, pcfg: PerceptionConfig) -> tuple[float, float]:
    """Rows of the levelled image (px) where the horizon's edge lies: from ``horizon_above_px`` above to
    ``horizon_below_px`` below the level line (the centre row)."""
    return cam.cy - pcfg.edges.horizon_above_px, cam.cy + pcfg.edges.horizon_below_px


def top_in_horizon_band(top_ned_m: np.ndarray, pose: Pose, cam: PinholeCamera, pcfg: PerceptionConfig) -> bool:
    """Whether the top's predicted row (levelled image, from the measured top and the pose) lies within
    HORIZON_CLEAR_PX of the horizon's band, where its edge and the horizon's cannot be told apart."""
    rel = np.asarray(top_ned_m, dtype=float) - pose.pos_ned_m
    yaw = pose.yaw_rad
    x_l = math.cos(yaw) * rel[0] + math.sin(yaw) * rel[1]
    if x_l <= 1e-6:
        return True
    row = cam.cy + cam.fy * rel[2] / x_l
    lo, hi = horizon_band(cam, pcfg)
    return bool(lo - HORIZON_CLEAR_PX <= row <= hi + HORIZON_CLEAR_PX)


def top_point(gray: np.ndarray, box_uvwh, cam: PinholeCamera, pcfg: PerceptionConfig,
              R_body_to_ned: np.ndarray | None = None, expect_uv: np.ndarray | None = None,
              expect_radius_px: float | None = None) -> tuple[float, float] | None:
    """The upper contour point of the masked Canny in ``box_uvwh`` nearest the principal point's column (clipped
    into the box), its row refined to sub-pixel (:func:`~companion.perception.edges.refine_top_row`).

    The search window is the box grown upwards by ``TOP_SEARCH_GROWTH`` of its height (and 4 px): a detector's box
    edge is a few pixels off, and a box top below a thin peak would hide the peak from the edge detector (measured:
    the peak 3 px low at 65 m, 2.7 % on the depth).

    With the camera's attitude ``R_body_to_ned`` (when the camera looks down on the top), edges in the horizon's
    band (:func:`horizon_band`) are left out. Seen from above, the top lies below the horizon, whose edge was
    taken for it (measured: the top stuck within 2 px of the centre row for 10 s of the final approach and the
    EKF's depth drifted 17 m before it reset); while the top itself is in the band the pipeline gives no top
    (:func:`top_in_horizon_band`).

    With ``expect_uv`` (the measured top's projection) and ``expect_radius_px``, only edges within that radius of it
    can be the top: seen from above, something behind the tower (a tree) can stand higher in the image than its
    apex (measured: the top taken on a tree 48 px to the side for the whole refinement, which then gave up)."""
    u, v, w, h = (float(a) for a in box_uvwh)
    grow = TOP_SEARCH_GROWTH * h + 4.0
    res = masked_canny(gray, (u, v - grow / 2.0, w + 4.0, h + grow), pcfg.edges, with_contours=True)
    if res.window is None:
        return None
    x0, _, x1, _ = res.window
    col = min(max(cam.cx, x0), x1 - 1)
    if not res.contours:
        return None
    pts = np.concatenate([np.asarray(c).reshape(-1, 2) for c in res.contours])  # one array for every filter
    if R_body_to_ned is not None:  # looking down on the top: the horizon's edge is not the top's
        lo, hi = horizon_band(cam, pcfg)
        v_l = level_pixels(pts, R_body_to_ned, cam.cx, cam.cy, cam.fx, cam.fy)[:, 1]
        pts = pts[~((v_l >= lo) & (v_l <= hi))]
    if expect_uv is not None and expect_radius_px is not None:
        pts = pts[np.hypot(pts[:, 0] - float(expect_uv[0]), pts[:, 1] - float(expect_uv[1])) <= expect_radius_px]
        col = min(max(float(expect_uv[0]), x0), x1 - 1)  # the expected top's column, not the centre's
    contours = [pts] if len(pts) else []
    p = upper_contour_point(contours, col, pcfg.edges.top_tolerance_px)
    if p is None:
        return None
    v = refine_top_row(gray, p)
    return float(p[0]), float(v if math.isfinite(v) else p[1])


class PerceptionPipeline:
    def __init__(self, detector: Detector, pcfg: PerceptionConfig) -> None:
        self.detector = detector
        self.pcfg = pcfg
        self.tracker = Tracker(pcfg.tracker, pcfg.edges)
        self.motion = MotionDetector(pcfg.motion)
        self._motion_epoch = -1
        self._epoch = -1
        self._since_detect = 0
        self.detections_run = 0

    def _detect(self, frame: CameraFrame) -> list[Detection]:
        self.detections_run += 1
        return self.detector.detect(frame.rgb)

    def process(self, frame: CameraFrame, pose: Pose | None, req: PerceptionRequest) -> FramePerception:
        """Run what ``req`` asks on ``frame`` (RGB); never raises for a bad frame (it yields no detection)."""
        cam = frame.camera
        if req.mode is PerceptionMode.OFF:
            return FramePerception(frame.stamp_s, frame.seq, pose, epoch=req.epoch)
        gray = to_gray(frame.rgb)
        R, no_top, expect = None, False, None
        if req.top_ned_m is not None and pose is not None:  # looking down on the measured top
            R = pose.R
            no_top = top_in_horizon_band(np.asarray(req.top_ned_m), pose, cam, self.pcfg)
            if req.top_gate_px is not None:
                uv, in_front = cam.project(camera_from_world(np.asarray(req.top_ned_m, float), pose.pos_ned_m, R))
                expect = np.asarray(uv, float) if bool(in_front) else None
        if req.mode is PerceptionMode.DETECT:
            dets = self._detect(frame)
            tgt = choose_target(dets, req, cam, pose)
            top = top_point(gray, (tgt.u, tgt.v, tgt.w, tgt.h), cam, self.pcfg, R, expect, req.top_gate_px) \
                if tgt is not None and not no_top else None
            crop = crop_box(frame.rgb, tgt.u, tgt.v, tgt.w, tgt.h) if tgt is not None and req.crops else None
            return FramePerception(frame.stamp_s, frame.seq, pose, tuple(dets), tgt, top, None, epoch=req.epoch,
                                   crop=crop)
        if req.mode is PerceptionMode.MOTION:
            return self._motion(frame, gray, pose, req)
        if req.mode is PerceptionMode.STILL:
            dets = self._detect(frame)
            tgt = choose_target(dets, req, cam, pose)
            still = measure_still_rotor(gray, (tgt.u - 0.5 * tgt.w, tgt.v - 0.5 * tgt.h, tgt.u + 0.5 * tgt.w,
                                               tgt.v + 0.5 * tgt.h), sky_end_v=horizon_row(cam, pose)) \
                if tgt is not None else None
            return FramePerception(frame.stamp_s, frame.seq, pose, tuple(dets), tgt,
                                   still.mercedes_tip_uv if still is not None else None, epoch=req.epoch, still=still)
        if req.mode is PerceptionMode.STILL_TIP:
            return FramePerception(frame.stamp_s, frame.seq, pose, top_uv=self._still_tip(gray, cam, pose, req),
                                   epoch=req.epoch)
        if req.mode is PerceptionMode.TIP:
            return FramePerception(frame.stamp_s, frame.seq, pose, top_uv=self._projected_tip(gray, cam, pose, frame.stamp_s, req),
                                   epoch=req.epoch)
        # TRACK: (re)start from a detection on a new epoch or a lost track; re-seed every redetect_frames
        dets: list[Detection] = []
        tgt = None
        restart = req.epoch != self._epoch or self.tracker.status in ("idle", "lost")
        if restart or self._since_detect + 1 >= req.redetect_frames:
            dets = self._detect(frame)
            tgt = choose_target(dets, req, cam, pose)
            self._since_detect = 0
        else:
            self._since_detect += 1
        if restart:
            self.tracker.reset()
            if tgt is None:
                return FramePerception(frame.stamp_s, frame.seq, pose, tuple(dets), None, None, None, epoch=req.epoch)
            self._epoch = req.epoch
            tr = self.tracker.start(gray, (tgt.u, tgt.v, tgt.w, tgt.h), frame.stamp_s)
        else:
            box = (tgt.u, tgt.v, tgt.w, tgt.h) if tgt is not None else None
            tr = self.tracker.update(gray, frame.stamp_s, detection_box=box)
        top = top_point(gray, tr.box, cam, self.pcfg, R, expect, req.top_gate_px) \
            if tr.box is not None and not no_top else None
        return FramePerception(frame.stamp_s, frame.seq, pose, tuple(dets), tgt, top, tr, epoch=req.epoch)

    def _motion(self, frame: CameraFrame, gray: np.ndarray, pose: Pose | None,
                req: PerceptionRequest) -> FramePerception:
        """MOTION: the detector (the target), eq. (7) in ``req.motion_box`` (else the target's box grown by a
        quarter: the box of a turning rotor follows its blades), and with ``req.blade_model`` the upper tip
        (:func:`~companion.perception.blades.blade_tip_point`) on frames within ``mercedes_window_deg`` of a blade
        straight up. A new epoch restarts the frame differencing (the previous frames belong to another pose)."""
        if req.epoch != self._motion_epoch:
            self.motion.reset()
            self._motion_epoch = req.epoch
        dets = self._detect(frame)
        tgt = choose_target(dets, req, frame.camera, pose)
        box = req.motion_box
        if box is None and tgt is not None:
            box = (tgt.u, tgt.v, 1.25 * tgt.w, 1.25 * tgt.h)
        ms = None
        if box is not None:
            r = self.motion.update(gray, box, frame.stamp_s)
            if r.valid and r.raw_mask is not None:
                vv, uu = np.nonzero(r.raw_mask)
                ms = MotionSample(r.t0_s, r.t1_s, r.rotating, r.moving_fraction,
                                  np.column_stack([uu, vv]).astype(np.int16))
        top = None
        m = req.blade_model
        if m is not None and abs(m.upper_beta(frame.stamp_s)) <= math.radians(req.mercedes_window_deg):
            top = blade_tip_point(gray, m.upper_tip(frame.stamp_s), (m.x_bc, m.y_bc))
        return FramePerception(frame.stamp_s, frame.seq, pose, tuple(dets), tgt, top, None, epoch=req.epoch,
                               motion=ms)

    @staticmethod
    def _still_tip(gray: np.ndarray, cam: PinholeCamera, pose: Pose | None,
                   req: PerceptionRequest) -> tuple[float, float] | None:
        """STILL_TIP: a still rotor's highest tip (:func:`~companion.perception.still_rotor.upper_tip_point`) where
        it projects at the frame's pose; None without a pose."""
        if pose is None or req.top_ned_m is None or req.hub_ned_m is None:
            return None
        (tip, hub), front = cam.project(camera_from_world(np.array([req.top_ned_m, req.hub_ned_m], float),
                                                          pose.pos_ned_m, pose.R))
        if not bool(np.all(front)):
            return None
        return upper_tip_point(gray, np.asarray(tip, float), np.asarray(hub, float))

    @staticmethod
    def _projected_tip(gray: np.ndarray, cam: PinholeCamera, pose: Pose | None, stamp_s: float,
                       req: PerceptionRequest) -> tuple[float, float] | None:
        """TIP: the upper blade tip measured where the measured tip and hub project, on frames the blade model puts
        within ``mercedes_window_deg`` of a blade straight up; None on the others (and without a pose)."""
        m = req.blade_model
        if m is None or pose is None or req.top_ned_m is None or req.hub_ned_m is None \
                or abs(m.upper_beta(stamp_s)) > math.radians(req.mercedes_window_deg):
            return None
        tip, f1 = cam.project(camera_from_world(np.asarray(req.top_ned_m, float), pose.pos_ned_m, pose.R))
        hub, f2 = cam.project(camera_from_world(np.asarray(req.hub_ned_m, float), pose.pos_ned_m, pose.R))
        if not (bool(f1) and bool(f2)):
            return None
        return blade_tip_point(gray, np.asarray(tip, float), np.asarray(hub, float))
