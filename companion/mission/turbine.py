"""The wind-turbine measurement (paper sections III.A-III.C): the tower mission's hover, detection, alignment and
planar approach, with the turbine's own steps.

Steps: ``hover`` -> ``detect`` (active inference: the blade period and the confidence peak measured on the hover's
frames, the detection taken at the predicted peak) -> ``align`` -> ``approach`` -> ``rotor`` (at the approach
stop: eq. 7 tells a turning rotor; the blade fit, eq. 8; the upper tip measured on the frames near the 'Mercedes'
orientation) -> ``lambda`` (1 m steps up, a blade fit at each, until lambda holds, eqs. 9-10) -> ``servo`` (eq. 11
onto the predicted upper tip until ``|e| <= tolerance_px``, a fit at each step) -> ``tip`` (the tip measured again
there) -> ``done``: height and depth from the tip's rows at the approach stop and at the servo's end (eq. 4), the
altitude there corrected by the residual row at the measured depth.

One sighting at a settled pose: ``fit_frames`` frames of motion (after settling: the camera still) fitted by eq. 8,
then, where the step wants the tip itself, ``tip_frames`` frames that the fit puts within ``mercedes_window_deg`` of
a blade straight up, whose tips are measured in the image
(:func:`~companion.perception.blades.blade_tip_point`): the fit's own tip lies several pixels low (the motion
masks miss the thin tips), so the measured tips give the blade length the later fits predict the tip with.

Left for later (documented in docs/architecture.md): a still rotor (the mission aborts and says so), the final
approach with the EKF onto the tip, the stand-off refinement. Nothing here reads simulator truth.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from companion.control.follower import PathFollower
from companion.estimation.camera_model import PinholeCamera
from companion.estimation.geometry import (LambdaEstimator, height_and_depth_from_two_rows, level_pixel,
                                          servo_setpoint_z)
from companion.mission.tower import TowerMission
from companion.mission.types import (FramePerception, HeightMeasurement, PerceptionMode, RowSighting, Severity,
                                     TargetEstimate, VehicleSnapshot)
from companion.perception.blades import BladeFitter, BladeModel
from companion.perception.rotor_timing import calibrate_timing
from companion.planning.planner import PlannerParams
from configs.mission import MissionConfig
from configs.perception import BladesConfig, EkfConfig, ServoConfig

TURBINE_STEPS = ("rotor", "lambda", "servo", "tip")


def longest_uniform_run(t_s: np.ndarray, tol: float = 0.1) -> slice:
    """The longest run of frames whose gaps all lie within ``tol`` of the median gap (a dropped frame ends a run)."""
    t = np.asarray(t_s, dtype=float)
    if len(t) < 2:
        return slice(0, len(t))
    dt = np.diff(t)
    step = float(np.median(dt))
    ok = np.abs(dt - step) <= tol * step
    best, start, best_len = (0, 1), 0, 1
    for i, good in enumerate(ok):
        if not good:
            start = i + 1
        elif i + 2 - start > best_len:
            best_len, best = i + 2 - start, (start, i + 2)
    return slice(*best)


class TurbineMission(TowerMission):
    """The turbine mission; see the module docstring."""

    AFTER_APPROACH = "rotor"

    def __init__(self, cfg: MissionConfig, camera: PinholeCamera, planner: PlannerParams, follower: PathFollower,
                 ekf_cfg: EkfConfig, servo_cfg: ServoConfig, blades_cfg: BladesConfig) -> None:
        super().__init__(cfg, camera, planner, follower, ekf_cfg)
        self.tcfg = cfg.turbine
        self.servo_cfg = servo_cfg
        self.fitter = BladeFitter(blades_cfg)
        self.lam = LambdaEstimator(servo_cfg.lambda_m_steps, servo_cfg.lambda_rel_tol, servo_cfg.min_dz_m)
        self.model: BladeModel | None = None
        self.blade_px: float = math.nan  # the blade length measured (hub row - tip row at 'Mercedes'), px
        self._phase = "fit"  # within a sighting: fit, then tips
        self._fit_pose = None  # the pose of the last fit's last frame (levels its pixels)
        self._fit_fails = 0
        self._rotating = False
        self._tips: list[tuple[float, float, float]] = []  # (stamp, levelled row above centre, altitude)
        self._tips_raw_v: list[float] = []
        self._tips_since_s = math.nan
        self._low: RowSighting | None = None
        self._servo_iter = 0
        self._cal: list[tuple[float, np.ndarray, float]] = []  # (stamp, crop, confidence) at the hover
        self._peak_s = math.nan
        self._t_lambda_s = math.nan
        self._t_servo_s = math.nan
        self.details: dict = {"active_inference": {"predictor": self.tcfg.predictor}}

    # ------------------------------------------------------------------ helpers
    def _needs_frames(self) -> bool:
        return super()._needs_frames() or self.step_name in TURBINE_STEPS

    def _finish(self, t_s: float, success: bool, reason: str, end: str) -> None:
        super()._finish(t_s, success, reason, end)
        if self._report is not None:
            self._report = dataclasses.replace(self._report, turbine=dict(self.details))

    def _motion_request(self, model: BladeModel | None = None) -> None:
        """MOTION mode from the next frame on, frame differencing restarted (a new pose), tips with ``model``."""
        self._req = dataclasses.replace(self._req, mode=PerceptionMode.MOTION, epoch=self._req.epoch + 1,
                                        blade_model=model, mercedes_window_deg=self.tcfg.mercedes_window_deg,
                                        crops=False)

    def _goto_sighting(self, goal: np.ndarray, vs: VehicleSnapshot, t: float) -> None:
        """Fly to ``goal`` (the heading kept) and make a fresh sighting there."""
        self._goto(goal, self._heading_rad, t, vs.pose.pos_ned_m)
        self._start_sighting()

    def _start_sighting(self) -> None:
        self.fitter.reset()
        self._phase = "fit"
        self._tips, self._tips_raw_v = [], []
        self._tips_since_s = math.nan
        self._motion_request(None)

    def _fit_frame(self, vs: VehicleSnapshot, fp: FramePerception | None, t: float) -> bool | None:
        """Feed one frame's motion to the blade fit once settled; True once a model is fitted, False when the fit
        failed (and was restarted), None while collecting."""
        if fp is None or not self._settled(vs):
            return None
        g = self._goal
        ms = fp.motion
        if ms is None or fp.pose is None or ms.t0_s < g.settled_since_s:
            return None
        mask_pts = ms.points_uv
        self.fitter.add_points(ms.t0_s, ms.t1_s, mask_pts)
        self._fit_pose = fp.pose
        self._rotating = ms.rotating
        if self.fitter.n_frames < self.tcfg.fit_frames:
            return None
        m = self.fitter.fit()
        if m is None or not math.isfinite(m.omega_radps) or m.omega_radps == 0.0:
            self._fit_fails += 1
            still = not self._rotating
            self._event("fallback", Severity.NOTICE, f"{self.step_name}: no blade fit over {self.fitter.n_frames} "
                        f"frames ({'the rotor looks still' if still else 'inconsistent motion'}; "
                        f"{self._fit_fails}/{self.tcfg.refit_retries})")
            if self._fit_fails > self.tcfg.refit_retries:
                self._abort(t, "the rotor looks still: the still-rotor measurement is not built yet" if still
                            else "the blade fit (eq. 8) did not converge")
                return False
            self._start_sighting()
            return False
        self._fit_fails = 0
        self.model = m
        return True

    def _tip_model(self) -> BladeModel:
        """The fit with the measured blade length where known: where the perception looks for the tip."""
        m = self.model
        return dataclasses.replace(m, l_b=self.blade_px) if math.isfinite(self.blade_px) else m

    def _predicted_tip_row(self) -> float:
        """The upper tip at 'Mercedes' from the fit, with the measured blade length where known: px above the centre
        row of the levelled image (eq. 8: ``y_p = y_bc - l_b``)."""
        m = self.model
        l_b = self.blade_px if math.isfinite(self.blade_px) else m.l_b
        cam = self.cam
        _, v = level_pixel(np.array([m.x_bc, m.y_bc - l_b]), self._fit_pose.R, cam.cx, cam.cy, cam.fx, cam.fy)
        return cam.cy - float(v)

    def _tip_frame(self, vs: VehicleSnapshot, fp: FramePerception | None, t: float) -> RowSighting | None | bool:
        """Collect the measured tips of the frames near 'Mercedes'; the sighting once ``tip_frames`` are in, False
        when too few came in time (the fit is restarted)."""
        if not math.isfinite(self._tips_since_s):
            self._tips_since_s = t
        if fp is not None and fp.top_uv is not None and fp.pose is not None and fp.stamp_s >= self._tips_since_s:
            row = self._top_row(fp)
            if math.isfinite(row):
                self._tips.append((fp.stamp_s, row, fp.pose.altitude_m))
                self._tips_raw_v.append(float(fp.top_uv[1]))
        if len(self._tips) >= self.tcfg.tip_frames:
            a = np.array(self._tips)
            return RowSighting(float(np.median(a[:, 0])), float(np.median(a[:, 2])), float(np.median(a[:, 1])))
        wait = (self.tcfg.tip_frames + 1.5) * self.model.period_s / self.model.n_blades + 1.0
        if t - self._tips_since_s > wait:
            self._fit_fails += 1
            self._event("fallback", Severity.NOTICE, f"{self.step_name}: {len(self._tips)} of "
                        f"{self.tcfg.tip_frames} tips measured in {wait:.1f} s: fitting again "
                        f"({self._fit_fails}/{self.tcfg.refit_retries})")
            if self._fit_fails > self.tcfg.refit_retries:
                self._abort(t, "the upper blade tip could not be measured")
                return False
            self._start_sighting()
            return False
        return None

    def _sighting(self, vs, fp, t, want_tips: bool) -> RowSighting | bool | None:
        """One sighting (module docstring): True once fitted (``want_tips`` False), the tip's RowSighting (True),
        None while collecting, False after a failure."""
        if self._phase == "fit":
            ok = self._fit_frame(vs, fp, t)
            if not ok:
                return ok
            if not want_tips:
                return True
            self._phase = "tips"
            self._req = dataclasses.replace(self._req, blade_model=self._tip_model())
            return None
        res = self._tip_frame(vs, fp, t)
        if isinstance(res, RowSighting):
            self.blade_px = float(self.model.y_bc - np.median(self._tips_raw_v))
        return res

    # ------------------------------------------------------------------ active inference at the hover
    def _on_hover(self, vs, fp, t):
        out = super()._on_hover(vs, fp, t)
        if self.step_name == "detect" and self.tcfg.predictor != "none":
            self._req = dataclasses.replace(self._req, crops=True)
            self._cal = []
        return out

    def _on_detect(self, vs, fp, t):
        if self.tcfg.predictor == "none" or self.details["active_inference"].get("done"):
            return super()._on_detect(vs, fp, t)
        ai = self.details["active_inference"]
        if fp is None or fp.pose is None:
            return None
        conf = fp.target.confidence if fp.target is not None else 0.0
        if not math.isfinite(self._peak_s):  # calibrating: every frame of calibration_s
            self._cal.append((fp.stamp_s, fp.crop if fp.crop is not None else None, conf))
            if fp.stamp_s - self._cal[0][0] < self.tcfg.calibration_s:
                return None
            ts = np.array([c[0] for c in self._cal])
            run = longest_uniform_run(ts)
            frames = [c for c in self._cal[run] if c[1] is not None]
            confs = np.array([c[2] for c in self._cal])
            ai.update(standard_confidence_mean=float(confs.mean()), standard_confidence_min=float(confs.min()),
                      standard_confidence_max=float(confs.max()), calibration_frames=len(self._cal))
            try:
                if len(frames) != run.stop - run.start:
                    raise ValueError("frames without the turbine in the calibration run")
                timing = calibrate_timing(np.array([c[0] for c in frames]), np.stack([c[1] for c in frames]),
                                          np.array([c[2] for c in frames]), self.tcfg.min_period_s,
                                          self.tcfg.max_period_s)
            except ValueError as exc:
                self._event("fallback", Severity.NOTICE, f"active inference: no timing from {len(self._cal)} hover "
                            f"frames ({exc}): the standard detection")
                ai.update(done=True, failed=str(exc))
                self._req = dataclasses.replace(self._req, crops=False)
                self.t_step_s = t  # the standard detection's own timeout starts now
                return None
            dt1 = float(timing.dt1_s(fp.stamp_s))
            self._peak_s = fp.stamp_s + dt1
            ai.update(blade_period_s=timing.period_s, contrast=timing.contrast,
                      peak_to_trough=timing.peak_to_trough, dt1_s=dt1, frames_used=len(frames))
            self._event("measurement", Severity.INFO, f"active inference: blade period {timing.period_s:.3f} s "
                        f"(appearance contrast {timing.contrast:.2f}), confidence peak in {dt1:.2f} s; standard "
                        f"confidence {confs.mean():.3f} ({confs.min():.3f}-{confs.max():.3f})")
            return None
        half = 0.5 * float(np.median(np.diff([c[0] for c in self._cal])))
        if fp.stamp_s < self._peak_s - half:
            return None
        ai.update(done=True, active_confidence=conf, waited_s=fp.stamp_s - self._cal[-1][0],
                  peak_error_s=fp.stamp_s - self._peak_s)
        self._req = dataclasses.replace(self._req, crops=False)
        s = self._sample(fp)
        if s is None or fp.target is None or conf < self.cfg.detect.min_confidence:
            self.t_step_s = t
            self._event("fallback", Severity.NOTICE, f"active inference: no turbine at the predicted peak "
                        f"(confidence {conf:.3f}): the standard detection")
            return None
        self._event("measurement", Severity.INFO, f"active inference: {self.cfg.target} at ({s.u:.0f}, {s.v:.0f}) "
                    f"px, confidence {conf:.3f} at the predicted peak (standard mean {ai['standard_confidence_mean']:.3f})")
        self._req = dataclasses.replace(self._req, prefer_uv=(s.u, s.v))
        self._align_iter = 0
        self._enter("align", t)
        self._align_from([s], vs, t)
        return None

    # ------------------------------------------------------------------ the turbine's steps
    def _on_rotor(self, vs, fp, t):
        """At the approach stop: the first fit and the tip's sighting (the low row of eq. 4)."""
        if self._req.mode is not PerceptionMode.MOTION:
            self._start_sighting()
        res = self._sighting(vs, fp, t, want_tips=True)
        if isinstance(res, RowSighting):
            m = self.model
            self._low = res
            self.details["blade_fit"] = {"omega_radps": m.omega_radps, "period_s": m.period_s, "hub_px":
                                         [m.x_bc, m.y_bc], "l_b_fit_px": m.l_b, "l_b_measured_px": self.blade_px,
                                         "rms_deg": math.degrees(m.rms_rad), "samples": m.n_samples}
            self._event("measurement", Severity.INFO, f"rotor turning at {abs(m.omega_radps) * 60 / (2 * math.pi):.1f}"
                        f" rpm; hub ({m.x_bc:.1f}, {m.y_bc:.1f}) px, blade {self.blade_px:.1f} px measured "
                        f"({m.l_b:.1f} px from the motion); tip {res.row_px:+.2f} px above the centre row at "
                        f"{res.alt_m:.2f} m")
            self.lam.reset()
            self.lam.add(-self._predicted_tip_row(), -self._fit_pose.altitude_m)
            self._t_lambda_s = t
            self._enter("lambda", t)
            self._lambda_step(vs, t)
        elif res is None and self._step_timed_out(t, self.cfg.settle.step_timeout_s * 2):
            self._abort(t, "the rotor sighting timed out")
        return None

    def _lambda_step(self, vs, t) -> None:
        goal = self._goal.pos_ned_m.copy()
        goal[2] -= self.tcfg.lambda_step_m
        self._goto_sighting(goal, vs, t)

    def _on_lambda(self, vs, fp, t):
        """Eqs. (9)-(10): after each 1 m step the predicted tip's row against the altitude, until lambda holds."""
        res = self._sighting(vs, fp, t, want_tips=False)
        if res is True:
            # the estimator takes image rows (down) and NED z (down): lambda = -sum(dy dz) / sum(dz^2) > 0
            lam = self.lam.add(-self._predicted_tip_row(), -self._fit_pose.altitude_m)
            n = self.lam.n_steps
            if self.lam.converged or n >= self.tcfg.lambda_max_steps:
                if lam is None or not lam > 0.0:
                    self._abort(t, f"lambda did not settle in {n} steps")
                    return None
                x = self.cam.fy / lam
                self.details["lambda"] = {"lambda_px_per_m": lam, "steps": n, "converged": self.lam.converged,
                                          "time_s": t - self._t_lambda_s, "depth_m": x}
                self._event("measurement", Severity.INFO, f"lambda {lam:.3f} px/m after {n} steps "
                            f"({'held' if self.lam.converged else 'not yet steady: going on with it'}), "
                            f"{t - self._t_lambda_s:.1f} s; depth f/lambda {x:.1f} m")
                if x < self.cfg.final.standoff_m:
                    self._abort(t, f"the rotor is {x:.1f} m away, inside the stand-off {self.cfg.final.standoff_m:.0f}"
                                " m: no climb so close to it")
                    return None
                self._t_servo_s = t
                self._servo_iter = 0
                self._enter("servo", t)
                self._servo_step(vs, t)
            else:
                self._lambda_step(vs, t)
        elif res is None and self._step_timed_out(t, self.cfg.settle.step_timeout_s * self.tcfg.lambda_max_steps):
            self._abort(t, "the lambda steps timed out")
        return None

    def _servo_step(self, vs, t) -> None:
        """Eq. (11): ``z_des = z_w + (y_p - v0) / lambda`` (bounded), from the fit at this pose."""
        lam = self.lam.lam
        y_p = self.cam.cy - self._predicted_tip_row()  # the predicted tip's row in the levelled image
        z = -self._fit_pose.altitude_m
        z_des = servo_setpoint_z(z, y_p, self.cam.cy, lam, self.tcfg.servo_max_step_m)
        goal = self._goal.pos_ned_m.copy()
        goal[2] += z_des - z
        if -goal[2] > self.cfg.safety.max_altitude_m:
            self._abort(t, f"the tip lies above the altitude limit {self.cfg.safety.max_altitude_m:.0f} m")
            return
        self._servo_iter += 1
        self._goto_sighting(goal, vs, t)

    def _on_servo(self, vs, fp, t):
        res = self._sighting(vs, fp, t, want_tips=False)
        if res is True:
            e = -self._predicted_tip_row()  # y_p - v0 (px, + below the centre row)
            self.lam.add(e, -self._fit_pose.altitude_m)  # a servo step is a lambda step too (a longer one)
            if abs(e) <= self.tcfg.tolerance_px:
                self.details["servo"] = {"iterations": self._servo_iter, "time_s": t - self._t_servo_s,
                                         "residual_px": e, "lambda_px_per_m": self.lam.lam}
                self._event("measurement", Severity.INFO, f"servoing: the predicted tip {e:+.2f} px from the centre "
                            f"row after {self._servo_iter} steps, {t - self._t_servo_s:.1f} s")
                self._enter("tip", t)
                self._phase = "tips"
                self._tips, self._tips_raw_v, self._tips_since_s = [], [], math.nan
                self._req = dataclasses.replace(self._req, blade_model=self._tip_model())
            elif self._servo_iter >= self.tcfg.servo_max_iterations:
                self._abort(t, f"the servoing did not reach the tip in {self._servo_iter} steps ({e:+.1f} px)")
            else:
                self._servo_step(vs, t)
        elif res is None and self._step_timed_out(t, self.cfg.settle.step_timeout_s * self.tcfg.servo_max_iterations):
            self._abort(t, "the servoing timed out")
        return None

    def _on_tip(self, vs, fp, t):
        """The tip measured at the servo's end: the high row of eq. (4); height and depth; the report."""
        res = self._sighting(vs, fp, t, want_tips=True)
        if isinstance(res, RowSighting):
            low = self._low
            H, x = height_and_depth_from_two_rows(low.alt_m, low.row_px, res.alt_m, res.row_px, self.cam.fx)
            if not (math.isfinite(H) and math.isfinite(x) and H > 0.0 and x > 0.5):
                self._abort(t, f"height from the tip rows {low.row_px:.1f}/{res.row_px:.1f} px at "
                            f"{low.alt_m:.2f}/{res.alt_m:.2f} m is degenerate")
                return None
            hd = np.array([math.cos(self._heading_rad), math.sin(self._heading_rad)])
            top = np.array([*(np.asarray(self._goal.pos_ned_m[:2]) + hd * x), -H])
            self.estimate = TargetEstimate(self.cfg.target, height_m=H, depth_m=x, top_ned_m=top)
            self._estimate_changed = True
            self._measurements.append(HeightMeasurement("servo", H, x, low, res, frames=2))
            self._event("measurement", Severity.NOTICE, f"height {H:.2f} m (tip {res.row_px:+.2f} px at "
                        f"{res.alt_m:.2f} m, {low.row_px:+.2f} px at {low.alt_m:.2f} m), depth {x:.2f} m")
            self._enter("done", t)
            self._finish(t, True, "measured", self.cfg.end)
        elif res is None and self._step_timed_out(t, self.cfg.settle.step_timeout_s):
            self._abort(t, "the tip's sighting timed out")
        return None


