"""The wind-turbine measurement (paper sections III.A-III.C): the tower mission's hover, detection, alignment and
planar approach, with the turbine's own steps.

Steps: ``hover`` -> ``detect`` (active inference: the blade period and the confidence peak measured on the hover's
frames, the detection taken at the predicted peak) -> ``align`` -> ``approach`` -> ``rotor`` (at the approach
stop: eq. 7 tells a turning rotor; the blade fit, eq. 8; the upper tip measured on the frames near the 'Mercedes'
orientation) -> ``lambda`` (1 m steps up, a blade fit at each, until lambda holds, eqs. 9-10) -> ``servo`` (eq. 11
onto the predicted upper tip until ``|e| <= tolerance_px``, a fit at each step) -> ``final_approach`` (height
and depth from the tip's rows at the approach stop and at the servo's end, eq. 4; the EKF carries the tip's point,
the tip looked for where it projects, TIP perception mode) -> ``refine`` (at a stand-off below the tip, in front of
the rotor: two more rows of eq. 4 at close range, fused with the servoing's height by the inverse square of the
depths where the two agree within ``refine_agree_m``) -> ``done``.

One sighting at a settled pose: ``fit_frames`` frames of motion (after settling: the camera still) fitted by eq. 8,
then, where the step wants the tip itself, ``tip_frames`` frames that the fit puts within ``mercedes_window_deg`` of
a blade straight up, whose tips are measured in the image
(:func:`~companion.perception.blades.blade_tip_point`): the fit's own tip lies several pixels low (the motion
masks miss the thin tips), so the measured tips give the blade length the later fits predict the tip with.

A still rotor (no fit finds anything turning): ``rotor`` -> ``still_climb`` (the hub and the blade length in single
frames, STILL perception mode, at 3 m steps while the whole rotor stays against the sky; the rows of hub + blade
length against the altitudes give lambda, the depth and a first height) -> ``still_servo`` (eq. 11 onto the
highest tip, STILL_TIP mode; its height plus its drop below 'Mercedes') -> ``done``. Nothing here reads simulator
truth.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from companion.control.follower import PathFollower
from companion.estimation.camera_model import PinholeCamera
from companion.estimation.geometry import (LambdaEstimator, camera_from_world, depth_sigma_from_two_rows,
                                          height_and_depth_from_rows, height_and_depth_from_two_rows, level_pixel,
                                          servo_setpoint_z)
from companion.mission.tower import TowerMission
from companion.mission.types import (FramePerception, HeightMeasurement, PerceptionMode, RowSighting, Severity,
                                     TargetEstimate, VehicleSnapshot)
from companion.perception.blades import BladeFitter, BladeModel, RotorPhase
from companion.perception.rotor_timing import calibrate_timing
from companion.planning.planner import PlannerParams
from configs.mission import MissionConfig
from configs.perception import BladesConfig, EkfConfig, ServoConfig

TURBINE_STEPS = ("rotor", "lambda", "servo", "still_climb", "still_servo")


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
        self.model: BladeModel | None = None  # the last fit, its phase and speed kept over all fits (RotorPhase)
        self.phase = RotorPhase()
        self.hub_ned_m: np.ndarray | None = None
        self.blade_px: float = math.nan  # the blade length measured (hub row - tip row at 'Mercedes'), px
        self._phase = "fit"  # within a sighting: fit, then tips
        self._fit_hub_v = math.nan  # the first fit's hub row (px): the blade's length against the first tips
        # the last sighting's tip (u, v px), the altitude (m) and heading (rad) it was seen from
        self._tip_uv: tuple[float, float, float, float] | None = None
        self._fitted_here = False  # the current sighting made its own blade fit
        self._fit_fails = 0
        self._tip_fails = 0
        self._tip_cache: tuple[int, tuple[float, float, float] | None] = (-1, None)
        self._turned = 0  # frame differences left out of the fits: the camera turned
        self._angles: list[float] = []
        self._frame_R: dict[float, np.ndarray] = {}  # attitude of the recent frames by stamp (the stillness test)
        self._hover_omega = math.nan  # from the hover's blade period (active inference), where measured
        self._rotating = False
        self._motion_seen = 0  # motion frames (eq. 7) of this sighting's fit, moving pixels or not
        self._still = False  # the rotor is still: sightings measure its hub and blade length in single frames
        self._still_obs: list = []  # the StillRotor of each frame of the current sighting
        self._still_rows: list[RowSighting] = []  # a still rotor's climb: one sighting per step
        self._still_ref_px = math.nan  # a still rotor: the blade's length in the first sighting (px)
        self._still_lam = math.nan  # ... lambda (px/m) from the climb's line
        self._still_drop_m = 0.0  # ... how far the highest tip lies below the 'Mercedes' tip (m)
        self._tips: list[tuple[float, float, float]] = []  # (stamp, levelled row above centre, altitude)
        self._tips_raw: list[tuple[float, float]] = []
        self._tips_since_s = math.nan
        self._low: RowSighting | None = None
        self._servo_iter = 0
        self._cal: list[tuple[float, np.ndarray, float]] = []  # (stamp, crop, confidence) at the hover
        self._peak_s = math.nan
        self._t_lambda_s = math.nan
        self._t_servo_s = math.nan
        self.details: dict = {"active_inference": {"predictor": self.tcfg.predictor}}

    # ------------------------------------------------------------------ helpers
    @property
    def standoff_m(self) -> float:
        return self.tcfg.standoff_m

    @property
    def top_margin_px(self) -> float:
        return self.tcfg.top_margin_px

    def _standoff_z_ned(self, top_ned_m: np.ndarray) -> float:
        """Below the tip (NED z grows down): the tip seen against the sky."""
        return float(top_ned_m[2]) + self.tcfg.standoff_below_tip_m

    def _ekf_uv(self, fp: FramePerception) -> np.ndarray | None:
        """The tip measured on a 'Mercedes' frame, moved to straight up (:meth:`_tip_at_mercedes`); None on the
        others."""
        if fp.top_uv is None or fp.pose is None:
            return None
        got = self._tip_at_mercedes(fp)
        return np.array(got[:2]) if got is not None else None

    def _gate_top(self, fp: FramePerception | None) -> FramePerception | None:
        """The tower's gate about the measured top, but not for a still rotor's highest tip: it lies beside the
        'Mercedes' point the estimate holds, and the perception looked for it only near its own projection."""
        if self.step_name == "still_servo":
            return fp
        return super()._gate_top(fp)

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

    def _needs_fit(self) -> bool:
        """A fit at this sighting: none yet, or the fits so far span less than ``phase_span_s``."""
        return self.model is None or self.phase.span_s < self.tcfg.phase_span_s

    def _start_sighting(self, fit: bool | None = None) -> None:
        """A new sighting at the current goal: a blade fit first where one is needed (or asked for), then tips; for a
        still rotor, single frames in STILL mode."""
        self.fitter.reset()
        self._motion_seen = 0
        self._reset_tips()
        if self._still:
            self._phase = "still_tip" if self.step_name == "still_servo" else "still"
            mode = PerceptionMode.STILL_TIP if self._phase == "still_tip" else PerceptionMode.STILL
            self._req = dataclasses.replace(self._req, mode=mode, epoch=self._req.epoch + 1, blade_model=None,
                                            crops=False)
            return
        self._fitted_here = False
        if fit if fit is not None else self._needs_fit():
            self._phase = "fit"
            self._motion_request(None)
        else:
            self._phase = "tips"
            self._motion_request(self._tip_model())

    def _fit_frame(self, vs: VehicleSnapshot, fp: FramePerception | None, t: float) -> bool | None:
        """Feed one frame's motion to the blade fit once settled; True once a model is fitted, False when the fit
        failed (and was restarted), None while collecting."""
        if fp is None or not self._settled(vs):
            return None
        ms = fp.motion
        if fp.pose is not None:
            self._frame_R[fp.stamp_s] = fp.pose.R
            for k in [k for k in self._frame_R if k < fp.stamp_s - 2.0]:
                del self._frame_R[k]
        if ms is None or fp.pose is None or ms.t0_s < self._goal.settled_since_s:
            return None
        R0 = self._frame_R.get(ms.t0_s)
        if R0 is not None:
            self._angles.append(_angle_deg(R0, fp.pose.R))
        if R0 is not None and self._angles[-1] > self.tcfg.still_deg:
            self._turned += 1
            return None  # the camera turned between the two frames: the difference is not the blades'
        self.fitter.add_points(ms.t0_s, ms.t1_s, ms.points_uv)  # a still rotor's (next to) empty masks are left out
        self._motion_seen += 1
        self._rotating = ms.rotating
        if self._motion_seen < self.tcfg.fit_frames:
            return None
        m = self.fitter.fit()
        if m is not None and math.isfinite(self._hover_omega) \
                and abs(abs(m.omega_radps) - self._hover_omega) > self.tcfg.speed_tolerance * self._hover_omega:
            self._event("fallback", Severity.NOTICE, f"{self.step_name}: a blade fit at {_rpm(m.omega_radps):.1f} rpm "
                        f"against {_rpm(self._hover_omega):.1f} rpm from the hover's blade period: not used")
            m = None
        if m is None or not math.isfinite(m.omega_radps) or m.omega_radps == 0.0:
            self._fit_fails += 1
            still = not self._rotating
            self._event("fallback", Severity.NOTICE, f"{self.step_name}: no blade fit over {self.fitter.n_frames} "
                        f"frames ({'the rotor looks still' if still else 'inconsistent motion'}; {self._turned} left out as "
                        f"the camera turned; "
                        f"{self._fit_fails}/{self.tcfg.refit_retries})")
            if self._fit_fails > self.tcfg.refit_retries:
                if still:
                    self._event("measurement", Severity.NOTICE, f"{self.step_name}: the rotor is still: its hub and "
                                "blade length measured in single frames, the tip height reported as hub + blade length")
                    self._still = True
                    self.details["still_rotor"] = {"method": "hub + blade length, from the blades' lines in single "
                                                             "frames"}
                    self._start_sighting()
                    return False
                self._abort(t, "the blade fit (eq. 8) did not converge")
                return False
            self._start_sighting(fit=True)
            return False
        self._fit_fails = 0
        self._fitted_here = True
        if self.phase.model is None and math.isfinite(self._hover_omega):
            # the hover's blade period (0.1 % over 6 s of frames) is the first speed: one fit's is good to 2-10 %
            m = dataclasses.replace(m, omega_radps=math.copysign(self._hover_omega, m.omega_radps))
        chained, restarted = self.phase.add(m)
        if restarted:
            self._event("fallback", Severity.NOTICE, f"{self.step_name}: the rotor's phase is off the one measured "
                        f"so far ({_rpm(m.omega_radps):.1f} rpm in this fit, {_rpm(self.model.omega_radps):.1f} rpm "
                        "so far): measured afresh")
        self.model = chained
        self._event("measurement", Severity.DEBUG, f"{self.step_name}: blade fit: hub ({m.x_bc:.1f}, {m.y_bc:.1f}) "
                    f"px, blade {m.l_b:.1f} px, {_rpm(m.omega_radps):.2f} rpm in this fit, {_rpm(chained.omega_radps):.2f}"
                    f" rpm over {self.phase.span_s:.1f} s of fits; turns between differenced frames "
                    f"{np.median(self._angles) if self._angles else math.nan:.3f} deg median, "
                    f"{max(self._angles) if self._angles else math.nan:.3f} largest; {self._turned} left out")
        self._angles = []
        if not math.isfinite(self.blade_px):
            self._fit_hub_v = m.y_bc  # the first sighting's tips give the blade's length against this hub
        return True

    def _tip_model(self) -> BladeModel:
        """Where the perception looks for the tip: the rotor's phase, and the tip where the last sighting measured
        it, moved by lambda times the climb since (eq. 9); before any tip, the fit's own hub and blade."""
        m = self.model
        if self._tip_uv is None:
            return m
        lam = self.lam.lam if self.lam.lam is not None else 0.0
        u0, v0, alt0, yaw0 = self._tip_uv
        alt = -float(self._goal.pos_ned_m[2]) if self._goal is not None else alt0
        v = v0 + lam * (alt - alt0)  # a climb moves the tip down the image
        if self._phase == "tips" and self._fitted_here:  # straight above this sighting's own hub
            u = m.x_bc
        else:  # the column moved by the turn since (a yaw to the right moves it left)
            yaw = self._goal.yaw_rad if self._goal is not None else yaw0
            u = u0 - self.cam.fx * math.tan(math.remainder(yaw - yaw0, 2.0 * math.pi))
        return dataclasses.replace(m, x_bc=u, y_bc=v + self.blade_px, l_b=self.blade_px)

    def _tip_frame(self, vs: VehicleSnapshot, fp: FramePerception | None, t: float) -> RowSighting | None | bool:
        """Collect the measured tips of the frames near 'Mercedes'; the sighting once ``tip_frames`` are in, False
        when too few came in :meth:`_tips_wait_s`."""
        if not math.isfinite(self._tips_since_s):
            self._tips_since_s = t
        if fp is not None and fp.top_uv is not None and fp.pose is not None and fp.stamp_s >= self._tips_since_s:
            got = self._tip_at_mercedes(fp)
            uv = got[:2] if got is not None else None
            if uv is not None:
                self._add_tip(dataclasses.replace(fp, top_uv=uv))
        if len(self._tips) >= self.tcfg.tip_frames:
            return self._median_tip()
        if t - self._tips_since_s > self._tips_wait_s():
            return False
        return None

    def _tip_at_mercedes(self, fp: FramePerception) -> tuple[float, float, float] | None:
        """The measured tip moved to where it would be with its blade straight up: a frame near 'Mercedes' shows
        the blade at the angle ``beta`` its tip's column gives against the hub's (``sin beta = (u - u_hub) / l``),
        its tip ``l (1 - cos beta)`` below the highest (1.6 px at 7 deg, 220 px of blade, the stand-off's). The
        hub's column: this sighting's blade model (MOTION) or where the hub projects (TIP). Returns ``(u, v, beta)``;
        None where the blade leans more than ``mercedes_window_deg``. In TIP mode (the camera moving, no fits) the
        angle joins the rotor's phase, which would drift otherwise (measured: 4-5 deg a minute after the last fit).
        Once per frame."""
        if self._tip_cache[0] == fp.seq:
            return self._tip_cache[1]
        got = self._tip_straight_up(fp)
        if got is not None and self._req.mode is PerceptionMode.TIP:
            m = self.phase.add_angle(fp.stamp_s, got[2])
            if m is not None:
                self.model = m
                self._req = dataclasses.replace(self._req, blade_model=m)
        self._tip_cache = (fp.seq, got)
        return got

    def _tip_straight_up(self, fp: FramePerception) -> tuple[float, float, float] | None:
        u, v = float(fp.top_uv[0]), float(fp.top_uv[1])
        req = self._req
        if req.mode is PerceptionMode.TIP and self.hub_ned_m is not None and self.estimate.top_ned_m is not None:
            (hub, tip), front = self.cam.project(camera_from_world(np.stack([self.hub_ned_m, self.estimate.top_ned_m]),
                                                                   fp.pose.pos_ned_m, fp.pose.R))
            if not bool(np.all(front)):
                return None
            u_hub, l_px = float(hub[0]), float(np.hypot(*(tip - hub)))
        elif req.blade_model is not None:
            u_hub, l_px = req.blade_model.x_bc, req.blade_model.l_b
        else:
            return u, v, math.nan
        sb = (u - u_hub) / max(l_px, 1e-6)
        if abs(sb) > math.sin(math.radians(self.tcfg.mercedes_window_deg)):
            return None
        return u, v - l_px * (1.0 - math.sqrt(1.0 - sb * sb)), math.asin(sb)

    def _tips_wait_s(self) -> float:
        """How long ``tip_frames`` 'Mercedes' frames may take: three blade periods more, and a second."""
        return (self.tcfg.tip_frames + 3.0) * self.model.period_s / self.model.n_blades + 1.0

    def _reset_tips(self) -> None:
        self._tips, self._tips_raw, self._tip_poses, self._tips_since_s = [], [], [], math.nan

    def _add_tip(self, fp: FramePerception) -> bool:
        """One frame's tip (``fp.top_uv``) into this sighting: its levelled row, the altitude, the pixel and the
        pose; False where the row is not finite (nothing added)."""
        row = self._top_row(fp)
        if not math.isfinite(row):
            return False
        self._tips.append((fp.stamp_s, row, fp.pose.altitude_m))
        self._tips_raw.append(fp.top_uv)
        self._tip_poses.append(fp.pose)
        return True

    def _median_tip(self) -> RowSighting:
        """This sighting's frames as one: the medians of their stamps, altitudes and rows."""
        a = np.array(self._tips)
        return RowSighting(float(np.median(a[:, 0])), float(np.median(a[:, 2])), float(np.median(a[:, 1])))

    def _sighting(self, vs, fp, t) -> RowSighting | bool | None:
        """One sighting (module docstring): the tip's RowSighting, None while collecting, False after a failure
        (a new sighting with a fit has started, or the mission aborted)."""
        if self._phase == "still":
            return self._still_sighting(vs, fp, t)
        if self._phase == "still_tip":
            return self._upper_tip_sighting(vs, fp, t)
        if self._phase == "fit":
            ok = self._fit_frame(vs, fp, t)
            if not ok:
                return ok
            self._phase = "tips"
            self._req = dataclasses.replace(self._req, blade_model=self._tip_model())
            return None
        if not self._settled(vs):
            return None
        res = self._tip_frame(vs, fp if fp is not None and fp.stamp_s >= self._goal.settled_since_s else None, t)
        if isinstance(res, RowSighting):
            u, v = np.median(np.array(self._tips_raw), axis=0)
            if not math.isfinite(self.blade_px):
                self.blade_px = float(self._fit_hub_v - v)
            self._tip_uv = (float(u), float(v), res.alt_m, float(np.median([p.yaw_rad for p in self._tip_poses])))
            self._tip_fails = 0
            self._event("measurement", Severity.DEBUG, f"{self.step_name}: tip at ({u:.1f}, {v:.2f}) px, "
                        f"{res.row_px:+.2f} px above the centre row (levelled) at {res.alt_m:.2f} m, "
                        f"{len(self._tips)} 'Mercedes' frames")
        elif res is False:
            self._tip_fails += 1
            self._event("fallback", Severity.NOTICE, f"{self.step_name}: {len(self._tips)} of {self.tcfg.tip_frames} "
                        f"tips measured in {self._tips_wait_s():.1f} s: fitting again "
                        f"({self._tip_fails}/{self.tcfg.refit_retries})")
            if self._tip_fails > self.tcfg.refit_retries:
                self._abort(t, "the upper blade tip could not be measured")
                return False
            self._tip_uv = None  # the prediction failed: look where the new fit says
            self._start_sighting(fit=True)
        return res

    def _still_sighting(self, vs, fp, t) -> RowSighting | bool | None:
        """A still rotor's sighting: ``still_frames`` settled frames whose hub and blade length
        (:func:`~companion.perception.still_rotor.measure_still_rotor`) put the tip a blade straight up would have;
        the medians. The climb keeps the distance, so the blade's length in pixels stays the first sighting's: a frame
        more than ``still_blade_tol`` off it is left out (a tip taken from something else). False (and a new
        sighting) when they take longer than ``still_timeout_s``; the mission aborts after ``refit_retries`` such
        failures in a row."""
        if not self._settled(vs):
            return None
        if not math.isfinite(self._tips_since_s):
            self._tips_since_s, self._still_obs = t, []
        ref = self._still_ref_px
        if fp is not None and fp.still is not None and fp.pose is not None \
                and fp.stamp_s >= max(self._tips_since_s, self._goal.settled_since_s) \
                and (not math.isfinite(ref) or abs(fp.still.blade_px / ref - 1.0) <= self.tcfg.still_blade_tol):
            if self._add_tip(fp):
                self._still_obs.append(fp.still)
        if len(self._tips) >= self.tcfg.still_frames and not math.isfinite(ref):
            # the first sighting sets the blade's length: its frames must agree on it
            lengths = np.array([o.blade_px for o in self._still_obs])
            keep = np.abs(lengths / np.median(lengths) - 1.0) <= self.tcfg.still_blade_tol
            if keep.sum() < self.tcfg.still_frames:
                k = np.flatnonzero(keep)
                self._tips = [self._tips[i] for i in k]
                self._tips_raw = [self._tips_raw[i] for i in k]
                self._tip_poses = [self._tip_poses[i] for i in k]
                self._still_obs = [self._still_obs[i] for i in k]
        if len(self._tips) >= self.tcfg.still_frames:
            res = self._median_tip()
            obs = self._still_obs
            self.blade_px = float(np.median([o.blade_px for o in obs]))
            if not math.isfinite(ref):
                self._still_ref_px = self.blade_px
            hub = np.median(np.array([o.hub_uv for o in obs]), axis=0)
            self._tip_fails = 0
            self.details["still_rotor"].update(hub_px=[float(hub[0]), float(hub[1])], blade_px=self.blade_px,
                                               tips_seen=int(np.median([len(o.tips_uv) for o in obs])),
                                               blade_angle_deg=math.degrees(obs[len(obs) // 2].beta0_rad))
            self._event("measurement", Severity.DEBUG, f"{self.step_name}: still rotor: hub ({hub[0]:.1f}, "
                        f"{hub[1]:.1f}) px, blade {self.blade_px:.1f} px; tip {res.row_px:+.2f} px above the centre row"
                        f" (levelled) at {res.alt_m:.2f} m, {len(self._tips)} frames")
            return res
        if t - self._tips_since_s > self.tcfg.still_timeout_s:
            self._tip_fails += 1
            self._event("fallback", Severity.NOTICE, f"{self.step_name}: the still rotor measured on {len(self._tips)} "
                        f"of {self.tcfg.still_frames} frames in {self.tcfg.still_timeout_s:.1f} s "
                        f"({self._tip_fails}/{self.tcfg.refit_retries})")
            if self._tip_fails > self.tcfg.refit_retries:
                self._abort(t, "the still rotor's hub and blades could not be measured in the image")
                return False
            self._start_sighting()
            return False
        return None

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
            self._hover_omega = 2.0 * math.pi / (self.fitter.cfg.n_blades * timing.period_s)
            ai.update(blade_period_s=timing.period_s, contrast=timing.contrast,
                      peak_to_trough=timing.peak_to_trough, dt1_s=dt1, frames_used=len(frames))
            self._event("measurement", Severity.INFO, f"active inference: blade period {timing.period_s:.3f} s "
                        f"(appearance contrast {timing.contrast:.2f}), confidence peak in {dt1:.2f} s; standard "
                        f"confidence {confs.mean():.3f} ({confs.min():.3f}-{confs.max():.3f})")
            return None
        half = 0.5 * float(np.median(np.diff([c[0] for c in self._cal])))
        if fp.stamp_s < self._peak_s - half:
            return None
        ai.update(done=True, active_confidence=conf, active_stamp_s=fp.stamp_s, waited_s=fp.stamp_s - self._cal[-1][0],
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
        if self._req.mode not in (PerceptionMode.MOTION, PerceptionMode.STILL):
            self._start_sighting(fit=True)
        res = self._sighting(vs, fp, t)
        if isinstance(res, RowSighting) and self._still:
            self._low = res
            sr = self.details["still_rotor"]
            self.details["blade_fit"] = {"omega_radps": 0.0, "hub_px": sr["hub_px"], "l_b_measured_px": self.blade_px}
            self._event("measurement", Severity.INFO, f"still rotor: hub ({sr['hub_px'][0]:.1f}, {sr['hub_px'][1]:.1f}) "
                        f"px, blade {self.blade_px:.1f} px ({sr['tips_seen']} tips seen); the tip a blade straight up "
                        f"would have {res.row_px:+.2f} px above the centre row at {res.alt_m:.2f} m")
            self._still_rows = [res]
            self._t_lambda_s = t
            self.details["pixel_error"] = [[res.stamp_s, -res.row_px, res.alt_m]]
            self._enter("still_climb", t)
            self._still_climb_step(vs, t)
        elif isinstance(res, RowSighting):
            m = self.model
            self._low = res
            self.details["blade_fit"] = {"omega_radps": m.omega_radps, "period_s": m.period_s, "hub_px":
                                         [m.x_bc, m.y_bc], "l_b_fit_px": m.l_b, "l_b_measured_px": self.blade_px,
                                         "rms_deg": math.degrees(m.rms_rad), "samples": m.n_samples}
            self._event("measurement", Severity.INFO, f"rotor turning at {_rpm(m.omega_radps):.1f} rpm; hub "
                        f"({m.x_bc:.1f}, {m.y_bc:.1f}) px, blade {self.blade_px:.1f} px measured ({m.l_b:.1f} px from "
                        f"the motion); tip {res.row_px:+.2f} px above the centre row at {res.alt_m:.2f} m")
            self._start_lambda(res, vs, t)
        elif res is None and self._step_timed_out(t, self.cfg.settle.step_timeout_s * 2):
            self._abort(t, "the rotor sighting timed out")
        return None

    # ------------------------------------------------------------------ a still rotor
    def _tip_point(self, H: float, x: float) -> np.ndarray:
        """The tip (world NED) at height ``H`` and depth ``x``: along the camera's axis from the last sighting's
        middle pose, and to its side by the tip's column there (levelled, eq. 6)."""
        p = self._tip_poses[len(self._tip_poses) // 2]
        u_l, _ = level_pixel(np.median(np.array(self._tips_raw), axis=0), p.R, self.cam.cx, self.cam.cy,
                             self.cam.fx, self.cam.fy)
        side, yaw = x * (float(u_l) - self.cam.cx) / self.cam.fx, p.yaw_rad
        return np.array([p.pos_ned_m[0] + x * math.cos(yaw) - side * math.sin(yaw),
                         p.pos_ned_m[1] + x * math.sin(yaw) + side * math.cos(yaw), -H])

    def _still_climb_step(self, vs, t) -> None:
        goal = self._goal.pos_ned_m.copy()
        goal[2] -= self.tcfg.still_step_m
        self._goto_sighting(goal, vs, t)

    def _lowest_tip_row(self) -> float:
        """The lowest tip of this sighting's frames, its row above the centre row of the levelled image (px)."""
        rows = []
        for o, p in zip(self._still_obs, self._tip_poses):
            v_low = max(o.tips_uv, key=lambda uv: uv[1])
            rows.append(self.cam.cy - level_pixel(v_low, p.R, self.cam.cx, self.cam.cy, self.cam.fx, self.cam.fy)[1])
        return float(np.median(rows)) if rows else math.nan

    def _on_still_climb(self, vs, fp, t):
        """A still rotor: steps up with a sighting after each while the whole rotor stays against the sky, then the
        height and depth from all the sightings' rows against their altitudes (eq. 4 by least squares: ``row = lambda
        (H - alt)``, ``x = f / lambda``)."""
        res = self._sighting(vs, fp, t)
        if isinstance(res, RowSighting):
            self._still_rows.append(res)
            self.details["pixel_error"].append([res.stamp_s, -res.row_px, res.alt_m])
            a = np.array([[s.alt_m, s.row_px] for s in self._still_rows])
            lam = -np.polyfit(a[:, 0], a[:, 1], 1)[0] if len(a) >= 2 else math.nan
            low = self._lowest_tip_row()
            room = low - (lam if lam > 0 else 0.0) * self.tcfg.still_step_m  # the lowest tip after another step
            if len(a) < self.tcfg.still_sightings and room >= self.tcfg.still_horizon_margin_px:
                self._still_climb_step(vs, t)
                return None
            self._still_measured(a, vs, t)
        elif res is None and self._step_timed_out(t, self.cfg.settle.step_timeout_s * self.tcfg.still_sightings):
            self._abort(t, "the still rotor's climb timed out")
        return None

    def _still_measured(self, a: np.ndarray, vs, t) -> None:
        """Height and depth of the tip a blade straight up would have, from the climb's sightings (``a``: altitude m,
        row px above the centre row); the report and the end."""
        H, x, n = height_and_depth_from_rows(a[:, 0], a[:, 1], self.cam.fy)
        if not (math.isfinite(H) and math.isfinite(x)):
            self._abort(t, f"a still rotor: the rows of {len(a)} sightings give no line (eq. 4): no height")
            return
        lam = self.cam.fy / x
        resid_px = float(np.sqrt(np.median((a[:, 1] - lam * (H - a[:, 0])) ** 2)))
        if x < self.standoff_m or not math.isfinite(H) or H <= 0.0:
            self._abort(t, f"a still rotor: height {H:.1f} m at {x:.1f} m from its rows is not plausible")
            return
        top = self._tip_point(H, x)
        blade_m = self.blade_px * x / self.cam.fy
        self.hub_ned_m = top + np.array([0.0, 0.0, blade_m])
        span = float(a[:, 0].max() - a[:, 0].min())
        self.details["blade_fit"].update(blade_length_m=blade_m, hub_height_m=H - blade_m,
                                         hub_ned_m=[float(v) for v in self.hub_ned_m])
        self.details["still_rotor"].update(lambda_px_per_m=lam, sightings=len(a), sightings_used=n, climb_m=span,
                                           row_residual_px=resid_px, time_s=t - self._t_lambda_s)
        self.estimate = TargetEstimate(self.cfg.target, height_m=H, depth_m=x, top_ned_m=top)
        self._estimate_changed = True
        first, last = self._still_rows[0], self._still_rows[-1]
        self._measurements.append(HeightMeasurement("still", H, x, first, last, frames=n, used=False))
        self._event("measurement", Severity.NOTICE, f"height {H:.2f} m (a still rotor: hub {H - blade_m:.2f} m + "
                    f"blade {blade_m:.2f} m), depth {x:.2f} m, from {n} of {len(a)} sightings over {span:.1f} m of "
                    f"climb (lambda {lam:.3f} px/m, rows {resid_px:.2f} px off the line, median); servoing onto the "
                    "highest tip")
        # the highest tip: below the 'Mercedes' tip by the last sighting's drop, beside the hub by its column
        obs = self._still_obs
        drop_m = float(np.median([o.upper_drop_px for o in obs])) * x / self.cam.fy
        du = float(np.median([o.upper_tip_uv[0] - o.hub_uv[0] for o in obs])) * x / self.cam.fx
        yaw = self._tip_poses[len(self._tip_poses) // 2].yaw_rad
        up = self.hub_ned_m + np.array([-du * math.sin(yaw), du * math.cos(yaw), -(blade_m - drop_m)])
        self._still_lam, self._still_drop_m = lam, drop_m
        self.details["still_rotor"].update(climb_height_m=H, drop_m=drop_m)
        self._req = dataclasses.replace(self._req, top_ned_m=tuple(float(c) for c in up),
                                        hub_ned_m=tuple(float(c) for c in self.hub_ned_m))
        self._servo_iter = 0
        self._t_servo_s = t
        self._enter("still_servo", t, f"height {H:.2f} m from the climb")
        self._servo_step(RowSighting(last.stamp_s, last.alt_m, self.cam.fy * (-up[2] - last.alt_m) / x), vs, t,
                         lam=lam)

    def _upper_tip_sighting(self, vs, fp, t) -> RowSighting | bool | None:
        """``still_frames`` settled frames of the highest tip (STILL_TIP mode): the medians; False after
        ``still_timeout_s`` (a new sighting; an abort after ``refit_retries`` in a row)."""
        if not self._settled(vs):
            return None
        if not math.isfinite(self._tips_since_s):
            self._tips_since_s = t
        if fp is not None and fp.top_uv is not None and fp.pose is not None \
                and fp.stamp_s >= max(self._tips_since_s, self._goal.settled_since_s):
            self._add_tip(fp)
        if len(self._tips) >= self.tcfg.still_frames:
            self._tip_fails = 0
            return self._median_tip()
        if t - self._tips_since_s > self.tcfg.still_timeout_s:
            self._tip_fails += 1
            self._event("fallback", Severity.NOTICE, f"{self.step_name}: the highest tip seen on {len(self._tips)} of "
                        f"{self.tcfg.still_frames} frames ({self._tip_fails}/{self.tcfg.refit_retries})")
            if self._tip_fails > self.tcfg.refit_retries:
                self._still_done(t, None, "the highest tip was lost: the climb's height")
                return False
            self._start_sighting()
            return False
        return None

    def _on_still_servo(self, vs, fp, t):
        """Eq. (11) with the climb's lambda onto the highest tip, until it lies within ``tolerance_px`` of the centre
        row; its height there plus its drop below the 'Mercedes' tip is the report's."""
        res = self._sighting(vs, fp, t)
        if isinstance(res, RowSighting):
            e = -res.row_px
            self.details["pixel_error"].append([res.stamp_s, e, res.alt_m])
            if abs(e) <= self.tcfg.tolerance_px:
                self._still_done(t, res, "measured (a still rotor: hub + blade length)")
            elif self._servo_iter >= self.tcfg.servo_max_iterations:
                self._still_done(t, None, f"the servoing did not reach the highest tip in {self._servo_iter} steps: "
                                 "the climb's height")
            else:
                self._servo_step(res, vs, t, lam=self._still_lam)
        elif res is None and self._step_timed_out(t, self.cfg.settle.step_timeout_s * self.tcfg.servo_max_iterations):
            self._still_done(t, None, "the servoing timed out: the climb's height")
        return None

    def _still_done(self, t: float, high: RowSighting | None, reason: str) -> None:
        """The report: with ``high`` (the highest tip within tolerance of the centre row) its height (the
        altitude, the residual row at the climb's depth) plus its drop; else the climb's height stands."""
        H_climb = self.estimate.height_m
        if high is not None:
            H_up = high.alt_m + high.row_px / self._still_lam
            H = H_up + self._still_drop_m
            self.details["still_rotor"].update(servo_iterations=self._servo_iter, servo_time_s=t - self._t_servo_s,
                                               upper_tip_height_m=H_up, residual_px=-high.row_px)
            self.estimate = dataclasses.replace(self.estimate, height_m=H,
                                                top_ned_m=np.array([*self.estimate.top_ned_m[:2], -H]))
            self._estimate_changed = True
            self.details["blade_fit"].update(hub_height_m=H - self.details["blade_fit"]["blade_length_m"])
            self._event("measurement", Severity.NOTICE, f"height {H:.2f} m: the highest tip {H_up:.2f} m (its row "
                        f"{high.row_px:+.2f} px at {high.alt_m:.2f} m) + {self._still_drop_m:.2f} m below 'Mercedes'; "
                        f"the climb's line gave {H_climb:.2f} m")
        else:
            self._measurements[-1] = dataclasses.replace(self._measurements[-1], used=True)
            self._event("fallback", Severity.NOTICE, f"{reason} ({H_climb:.2f} m)")
        self._enter("done", t)
        self._finish(t, True, reason if high is not None else f"measured (a still rotor: {reason})", self.cfg.end)

    def _start_lambda(self, res: RowSighting, vs, t) -> None:
        """The approach stop's sighting is lambda's first point and the low row of eq. (4)."""
        self.lam.reset()
        self.lam.add(-res.row_px, -res.alt_m)
        self._t_lambda_s = t
        self.details["pixel_error"] = [[res.stamp_s, -res.row_px, res.alt_m]]
        self._enter("lambda", t)
        self._lambda_step(vs, t)

    def _lambda_step(self, vs, t) -> None:
        goal = self._goal.pos_ned_m.copy()
        goal[2] -= self.tcfg.lambda_step_m
        self._goto_sighting(goal, vs, t)

    def _on_lambda(self, vs, fp, t):
        """Eqs. (9)-(10): after each 1 m step the tip's row against the altitude, until lambda holds."""
        res = self._sighting(vs, fp, t)
        if isinstance(res, RowSighting):
            self.details["pixel_error"].append([res.stamp_s, -res.row_px, res.alt_m])
            # image rows (down) against NED z (down): lambda = -sum(dy dz) / sum(dz^2) > 0
            lam = self.lam.add(-res.row_px, -res.alt_m)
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
                if x < self.standoff_m:
                    self._abort(t, f"the rotor is {x:.1f} m away, inside the stand-off {self.standoff_m:.0f} m: no "
                                "climb so close to it")
                    return None
                self._t_servo_s = t
                self._servo_iter = 0
                self._enter("servo", t)
                self._servo_step(res, vs, t)
            else:
                self._lambda_step(vs, t)
        elif res is None and self._step_timed_out(t, self.cfg.settle.step_timeout_s * self.tcfg.lambda_max_steps):
            self._abort(t, "the lambda steps timed out")
        return None

    def _servo_step(self, here: RowSighting, vs, t, lam: float | None = None) -> None:
        """Eq. (11): ``z_des = z_w + (y_p - v0) / lambda`` (bounded), from the tip's row at this pose; ``lam``:
        lambda (px/m), default the lambda steps' estimate."""
        z = -here.alt_m
        lam = self.lam.lam if lam is None else lam
        z_des = servo_setpoint_z(z, self.cam.cy - here.row_px, self.cam.cy, lam, self.tcfg.servo_max_step_m)
        goal = self._goal.pos_ned_m.copy()
        goal[2] += z_des - z
        if -goal[2] > self.cfg.safety.max_altitude_m:
            self._abort(t, f"the tip lies above the altitude limit {self.cfg.safety.max_altitude_m:.0f} m")
            return
        self._servo_iter += 1
        self._goto_sighting(goal, vs, t)

    def _on_servo(self, vs, fp, t):
        """Eq. (11) until the tip, measured on the 'Mercedes' frames, lies within ``tolerance_px`` of the centre row;
        that sighting is the high row of eq. (4)."""
        res = self._sighting(vs, fp, t)
        if isinstance(res, RowSighting):
            e = -res.row_px  # y_p - v0 (px, + below the centre row)
            self.details["pixel_error"].append([res.stamp_s, e, res.alt_m])
            self.lam.add(e, -res.alt_m)  # a servo step is a lambda step too (a longer one)
            if abs(e) <= self.tcfg.tolerance_px:
                self.details["servo"] = {"iterations": self._servo_iter, "time_s": t - self._t_servo_s,
                                         "residual_px": e, "lambda_px_per_m": self.lam.lam}
                self._event("measurement", Severity.INFO, f"servoing: the tip {e:+.2f} px from the centre row after "
                            f"{self._servo_iter} steps, {t - self._t_servo_s:.1f} s")
                self._measured(res, vs, t)
            elif self._servo_iter >= self.tcfg.servo_max_iterations:
                self._abort(t, f"the servoing did not reach the tip in {self._servo_iter} steps ({e:+.1f} px)")
            else:
                self._servo_step(res, vs, t)
        elif res is None and self._step_timed_out(t, self.cfg.settle.step_timeout_s * self.tcfg.servo_max_iterations):
            self._abort(t, "the servoing timed out")
        return None

    def _measured(self, res: RowSighting, vs, t) -> None:
        """Height and depth from the tip's rows at the approach stop and the servo's end (eq. 4); then the final
        approach, the tip looked for where it projects."""
        low = self._low
        # eq. (4) over every sighting of the climb (the approach stop's, lambda's, the servoing's), a wrong one left
        # out (a wrong tip at the approach stop made the two-row depth 6 % long once, and the stand-off 5 m short)
        pe = np.array(self.details["pixel_error"], dtype=float)
        H, x, n_rows = height_and_depth_from_rows(pe[:, 2], -pe[:, 1], self.cam.fy)
        if not (math.isfinite(H) and math.isfinite(x)):
            H, x = height_and_depth_from_two_rows(low.alt_m, low.row_px, res.alt_m, res.row_px, self.cam.fx)
            n_rows = 2
        if not (math.isfinite(H) and math.isfinite(x) and H > 0.0 and x > 0.5):
            self._abort(t, f"height from the tip rows {low.row_px:.1f}/{res.row_px:.1f} px at "
                        f"{low.alt_m:.2f}/{res.alt_m:.2f} m is degenerate")
            return
        top = self._tip_point(H, x)
        blade_m = self.blade_px * x / self.cam.fy
        self.hub_ned_m = top + np.array([0.0, 0.0, blade_m])
        self.details["blade_fit"].update(blade_length_m=blade_m, hub_height_m=H - blade_m,
                                         hub_ned_m=[float(c) for c in self.hub_ned_m])
        self.estimate = TargetEstimate(self.cfg.target, height_m=H, depth_m=x, top_ned_m=top)
        self._estimate_changed = True
        self._depth_sigma_m = depth_sigma_from_two_rows(x, res.alt_m - low.alt_m, self.cam.fy,
                                                        self.ekf.cfg.depth_row_sigma_px)
        self._measurements.append(HeightMeasurement("servo", H, x, low, res, frames=n_rows))
        self._event("measurement", Severity.NOTICE, f"height {H:.2f} m (tip {res.row_px:+.2f} px at "
                    f"{res.alt_m:.2f} m, {low.row_px:+.2f} px at {low.alt_m:.2f} m; {n_rows} of {len(pe)} sightings "
                    f"on the rows' line), depth {x:.2f} m; blade "
                    f"{blade_m:.2f} m, hub at {H - blade_m:.2f} m")
        self._enter("final_approach", t, f"height {H:.2f} m")
        # from here on the tip is looked for where it projects, on the 'Mercedes' frames: the camera moves
        self._req = dataclasses.replace(self._req, mode=PerceptionMode.TIP, epoch=self._req.epoch + 1,
                                        top_ned_m=tuple(float(c) for c in top),
                                        hub_ned_m=tuple(float(c) for c in self.hub_ned_m),
                                        blade_model=self.model, top_gate_px=self.cfg.final.top_gate_px)
        self._last_frame_s = t
        self._reset_tips()
        self._plan_final(vs, t)

    def _on_refine(self, vs, fp, t):
        """At the stand-off (below the tip, in front of the rotor): the tip's row there and ``refine_dz_m`` lower
        (the tip stays against the sky), two rows of eq. (4) at close range; where it agrees with the servoing's
        within ``refine_agree_m`` and its depth is the distance flown to within ``refine_depth_tol``, the report's
        height is the two weighted by the inverse square of their depths (else the servoing's stands: measured
        once, a wrong tip 9.7 px low gave -1.75 m where the servoing had +0.11 m; another, 6.5 px low, +0.59 m at a
        depth 14 % long). The EKF keeps updating on the 'Mercedes' frames."""
        self._ekf_step(fp)
        if not self._settled(vs):
            if self._step_timed_out(t, self.cfg.settle.step_timeout_s * 3):
                self._finish(t, True, "measured (the stand-off refinement timed out)", self.cfg.end)
            return None
        res = self._tip_frame(vs, fp if fp is not None and fp.stamp_s >= self._goal.settled_since_s else None, t)
        if res is False:
            self._event("fallback", Severity.NOTICE, f"refine: {len(self._tips)} of {self.tcfg.tip_frames} tips "
                        f"measured in {self._tips_wait_s():.1f} s: keeping {self.estimate.height_m:.2f} m")
            self._enter("done", t)
            self._finish(t, True, "measured (the tip was not seen at the stand-off)", self.cfg.end)
            return None
        if not isinstance(res, RowSighting):
            return None
        self._refine.append(res)
        self._reset_tips()
        if len(self._refine) == 1:
            goal = self._standoff_goal.copy()
            goal[2] += self.cfg.final.refine_dz_m  # down: below the tip, it stays against the sky
            self._goto(goal, self._heading_rad, t, vs.pose.pos_ned_m, self.cfg.final.refine_speed_mps)
            return None
        a, b = self._refine
        H, x = height_and_depth_from_two_rows(a.alt_m, a.row_px, b.alt_m, b.row_px, self.cam.fx)
        self._fuse_standoff_depth(vs, H, x, abs(b.alt_m - a.alt_m))
        # the rows' depth must be the one the vehicle flew to: the distance to the measured tip's point
        top = self.estimate.top_ned_m
        x_flown = float(np.hypot(*(np.asarray(top[:2]) - vs.pose.pos_ned_m[:2])))
        depth_ok = math.isfinite(x) and abs(x / x_flown - 1.0) <= self.tcfg.refine_depth_tol
        use = math.isfinite(H) and abs(H - self.estimate.height_m) <= self.tcfg.refine_agree_m and depth_ok
        self._measurements.append(HeightMeasurement("refine", H, x, a, b, used=use))
        if use:
            # each height's error grows with its range (a row error, an attitude error, times the depth): weights by
            # the inverse square of the depth (the stand-off's 44 m counts ten times the servoing's 140 m)
            H_servo, x_servo = self.estimate.height_m, self.estimate.depth_m
            w = x_servo ** 2 / (x_servo ** 2 + x ** 2)
            H_rep = w * H + (1.0 - w) * H_servo
            self._event("measurement", Severity.NOTICE, f"height at the stand-off {H:.2f} m (tip {a.row_px:+.2f} px "
                        f"at {a.alt_m:.2f} m, {b.row_px:+.2f} px at {b.alt_m:.2f} m), depth {x:.2f} m; from the "
                        f"servoing {H_servo:.2f} m at {x_servo:.0f} m; reported: {H_rep:.2f} m (weights {w:.2f} / "
                        f"{1.0 - w:.2f} by the inverse square of the depth)")
            self.estimate = dataclasses.replace(self.estimate, height_m=H_rep)
            self._estimate_changed = True
        else:
            self._event("fallback", Severity.NOTICE, f"the stand-off rows give {H:.2f} m at {x:.2f} m (the vehicle "
                        f"is {x_flown:.2f} m from the tip): keeping {self.estimate.height_m:.2f} m")
        self._enter("done", t)
        self._finish(t, True, "measured", self.cfg.end)
        return None


def _angle_deg(R0: np.ndarray, R1: np.ndarray) -> float:
    """The rotation angle between two attitudes (deg)."""
    c = 0.5 * (float(np.trace(R0.T @ R1)) - 1.0)
    return math.degrees(math.acos(max(-1.0, min(1.0, c))))


def _rpm(omega_radps: float) -> float:
    return abs(omega_radps) * 60.0 / (2.0 * math.pi)


