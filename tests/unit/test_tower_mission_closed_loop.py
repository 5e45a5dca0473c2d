"""The tower mission (companion/mission/tower.py) flown in a closed loop without any I/O.

A kinematic vehicle (the position follows the last setpoint with a first-order lag of 0.3 s, the yaw likewise,
always level) and synthetic perception: every 4th step of 0.02 s (12.5 Hz) the towers of a known world are
projected with the frame's pose through a pinhole camera; the box from the projected axis column and the top and
base rows (clipped to the image), the top point exactly. The target among the boxes is chosen by the pipeline's own
``choose_target`` with the mission's request, so the request's ``prefer_uv`` is what keeps a target.

Independent answers: the world's tower height and position, the vehicle's true pose, the configured envelope.
"""

from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import pytest

from companion.control.config import load_control_config
from companion.control.follower import PathFollower
from companion.control.geometric import GeometricController
from companion.control.types import OutputMode
from companion.estimation.camera_model import PinholeCamera
from companion.estimation.geometry import camera_from_world
from companion.estimation.pose import Pose
from companion.frames import wrap_pi
from companion.mission.safety import hold_output
from companion.mission.tower import TowerMission
from companion.mission.types import (FramePerception, MissionAction, MissionOutput, PerceptionMode,
                                     PerceptionRequest, VehicleSnapshot)
from companion.perception.detector.infer import Detection
from companion.perception.pipeline import choose_target
from companion.perception.tracker import TrackState
from configs.mission import MissionConfig, load_mission
from configs.perception import load_perception

CAM = PinholeCamera(320.0, 320.0, 320.0, 240.0, 640, 480)
DT = 0.02
FRAME_EVERY = 4  # 12.5 Hz of simulated time
TAU = 0.3
T0 = 1000.0  # the autopilot clock at the first sample
MAX_STEPS = 60000


@dataclass(frozen=True)
class Tower:
    north: float
    east: float
    height: float
    width: float = 6.0

    @property
    def top(self) -> np.ndarray:
        return np.array([self.north, self.east, -self.height])

    def horizontal_distance(self, pos_ned: np.ndarray) -> float:
        return math.hypot(pos_ned[0] - self.north, pos_ned[1] - self.east)


H_TRUE = 31.88
TOWER = Tower(130.0, 45.0, H_TRUE)


def _q_yaw(yaw: float) -> np.ndarray:
    return np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])


def _see(towers: list[Tower], pose: Pose) -> list[tuple[Detection, tuple[float, float] | None]]:
    """Every tower whose axis is in the image: its box (clipped to the image) and its top pixel (None when the top
    is outside the image)."""
    out = []
    R = pose.R
    for tw in towers:
        top_c = camera_from_world(tw.top, pose.pos_ned_m, R)
        base_c = camera_from_world(np.array([tw.north, tw.east, 0.0]), pose.pos_ned_m, R)
        if top_c[0] < 1.0:
            continue
        (ut, vt), _ = CAM.project(top_c)
        (_, vb), _ = CAM.project(base_c)
        if not -0.5 <= ut <= CAM.width - 0.5:
            continue
        v0, v1 = max(vt, -0.5), min(vb, CAM.height - 0.5)
        if v1 - v0 < 2.0:
            continue
        det = Detection(float(ut), float(0.5 * (v0 + v1)), float(CAM.fx * tw.width / top_c[0]), float(v1 - v0),
                        0.9, 0, "electric_tower")
        top = (float(ut), float(vt)) if -0.5 <= vt <= CAM.height - 0.5 else None
        out.append((det, top))
    return out


@dataclass
class Flight:
    """The closed loop. ``frames_ok(flight, k)``: whether step ``k`` (a frame step) delivers its frame;
    ``offboard(flight, k)``: the autopilot's offboard flag at step ``k``; ``towers(flight, k)``: the world."""

    towers: list[Tower]
    cfg: MissionConfig = field(default_factory=load_mission)
    frames_ok: Callable[["Flight", int], bool] = lambda f, k: True
    offboard: Callable[["Flight", int], bool] = lambda f, k: True
    towers_at: Callable[["Flight", int], list[Tower]] | None = None
    link_down: Callable[["Flight", int], bool] = lambda f, k: False  # telemetry lost at step k: not stepped

    def __post_init__(self) -> None:
        ccfg = load_control_config()
        follower = PathFollower(GeometricController(ccfg.control.model_copy(update={"output": "position"})))
        self.mission = TowerMission(self.cfg, CAM, ccfg.planning.to_params(), follower, load_perception().ekf)
        self.pos = np.array([0.0, 0.0, -5.0])
        self.vel = np.zeros(3)
        self.yaw = 0.0
        self.yaw_rate = 0.0
        self.sp = None
        self.req = PerceptionRequest()
        self.outputs: list[MissionOutput] = []
        self.stamps: list[float] = []
        self.poses: list[np.ndarray] = []  # the vehicle's position and yaw at each output's sample
        self.yaws: list[float] = []
        self.frame_steps: list[int] = []
        self.k = 0
        self.done_at: int | None = None
        self.paused_at: list[int] = []  # steps where a link pause began, and where the mission was told it ended
        self.restored_at: list[int] = []

    def pose(self, t: float) -> Pose:
        return Pose(t, self.pos.copy(), self.vel.copy(), _q_yaw(self.yaw), np.array([0.0, 0.0, self.yaw_rate]))

    def frame(self, pose: Pose, k: int) -> FramePerception:
        req = self.req
        if req.mode is PerceptionMode.OFF:
            return FramePerception(pose.stamp_s, k, pose, epoch=req.epoch)
        towers = self.towers_at(self, k) if self.towers_at is not None else self.towers
        seen = _see(towers, pose)
        dets = tuple(d for d, _ in seen)
        tgt = choose_target(dets, req, CAM, pose)
        if tgt is None:
            return FramePerception(pose.stamp_s, k, pose, dets, epoch=req.epoch)
        top = next(tp for d, tp in seen if d is tgt)
        track = None
        if req.mode is PerceptionMode.TRACK:
            box = (tgt.u, tgt.v, tgt.w, tgt.h)
            track = TrackState("tracking", box, box, (tgt.u, tgt.v), 50, False)
        return FramePerception(pose.stamp_s, k, pose, dets, tgt, top, track, epoch=req.epoch)

    def run(self, max_steps: int = MAX_STEPS, after_done: int = 100) -> "Flight":
        alpha = min(1.0, DT / TAU)
        while self.k < max_steps:
            k = self.k
            t = T0 + k * DT
            pose = self.pose(t)
            fp = None
            if k % FRAME_EVERY == 0 and self.frames_ok(self, k):
                fp = self.frame(pose, k)
                self.frame_steps.append(k)
            vs = VehicleSnapshot(pose, armed=True, mode="OFFBOARD", offboard=self.offboard(self, k), link_ok=True)
            if self.link_down(self, k):  # as the runtime does: a hold of the last known position, no mission step
                if len(self.paused_at) == len(self.restored_at):
                    self.paused_at.append(k)
                    self.sp = hold_output(self.poses[-1], self.yaws[-1])
            elif len(self.paused_at) > len(self.restored_at):
                self.restored_at.append(k)
                self.mission.link_restored(vs, t - self.stamps[-1])
            if len(self.paused_at) > len(self.restored_at):
                self._move(alpha)
                self.k += 1
                continue
            out = self.mission.step(vs, fp)
            self.outputs.append(out)
            self.stamps.append(t)
            self.poses.append(self.pos.copy())
            self.yaws.append(self.yaw)
            self.req = out.perception
            if out.setpoint is not None:
                self.sp = out.setpoint
            self._move(alpha)
            self.k += 1
            i = len(self.outputs) - 1  # the output's index (a step in a link pause has none)
            if out.done and self.done_at is None:
                self.done_at = i
            if self.done_at is not None and i - self.done_at >= after_done:
                break
        return self

    def _move(self, alpha: float) -> None:
        if self.sp is None:
            return
        # the vehicle: a first-order lag onto the last setpoint
        assert self.sp.mode is OutputMode.POSITION
        old = self.pos.copy()
        if np.all(np.isfinite(self.sp.pos_ned_m)):
            self.pos = self.pos + (self.sp.pos_ned_m - self.pos) * alpha
        self.vel = (self.pos - old) / DT
        dyaw = wrap_pi(self.sp.yaw_rad - self.yaw) * alpha if math.isfinite(self.sp.yaw_rad) else 0.0
        self.yaw = wrap_pi(self.yaw + dyaw)
        self.yaw_rate = dyaw / DT

    # ------------------------------------------------------------ views of the record
    def steps(self) -> list[str]:
        seq: list[str] = []
        for o in self.outputs:
            if not seq or seq[-1] != o.step:
                seq.append(o.step)
        return seq

    def events(self, kind: str | None = None) -> list[tuple[int, object]]:
        return [(i, e) for i, o in enumerate(self.outputs) for e in o.events if kind is None or e.kind == kind]

    def reports(self):
        return [(i, o.report) for i, o in enumerate(self.outputs) if o.report is not None]

    def first_step_in(self, name: str) -> int:
        return next(i for i, o in enumerate(self.outputs) if o.step == name)


def _check_envelope(fl: Flight) -> None:
    s = fl.cfg.safety
    n = 0
    for o in fl.outputs:
        sp = o.setpoint
        if sp is None:
            continue
        n += 1
        assert sp.mode is OutputMode.POSITION
        assert np.all(np.isfinite(sp.pos_ned_m)), sp
        assert math.hypot(sp.pos_ned_m[0], sp.pos_ned_m[1]) <= s.geofence_radius_m + 1e-9
        assert s.min_altitude_m - 1e-9 <= -sp.pos_ned_m[2] <= s.max_altitude_m + 1e-9
        if np.all(np.isfinite(sp.vel_ned_mps)):
            assert float(np.linalg.norm(sp.vel_ned_mps)) <= s.max_speed_mps + 1e-9
        assert math.isfinite(sp.yaw_rad)
    assert n > 0
    assert all("clipped" not in e.detail for _, e in fl.events("fault"))  # the mission never needed the clip


def _check_silent_after_done(fl: Flight) -> None:
    assert fl.done_at is not None, f"the mission did not end in {fl.k} steps: {fl.steps()}"
    assert len(fl.reports()) == 1 and fl.reports()[0][0] == fl.done_at
    for o in fl.outputs[fl.done_at + 1:]:
        assert o.setpoint is None and o.action is MissionAction.NONE and o.report is None and o.done


def _approach_stop_distance(fl: Flight) -> tuple[int, float]:
    (i, e), = [(i, e) for i, e in fl.events("measurement") if e.detail.startswith("approach stop")]
    return i, float(re.search(r"after ([0-9.]+) m", e.detail).group(1))


def _check_measured(fl: Flight, tower: Tower) -> None:
    (i_rep, rep), = fl.reports()
    assert rep.success, rep.reason
    assert fl.outputs[i_rep].action is MissionAction(fl.cfg.end)
    est = rep.estimate
    assert est.height_m == pytest.approx(tower.height, abs=0.05)
    # the depth: longitudinal, from the camera at the climb's end (the vehicle holds there when it is reported)
    i_est = next(i for i, o in enumerate(fl.outputs) if o.estimate is not None and math.isfinite(o.estimate.height_m))
    assert fl.outputs[i_est].step == "final_approach"
    pos = fl.poses[i_est]
    R = Pose(0.0, pos, np.zeros(3), _q_yaw(fl.yaws[i_est]), np.zeros(3)).R
    x_true = float(camera_from_world(tower.top, pos, R)[0])
    assert est.depth_m == pytest.approx(x_true, rel=0.005)
    assert est.depth_m == pytest.approx(tower.horizontal_distance(pos), rel=0.005)
    assert -pos[2] == pytest.approx(tower.height, abs=0.1)  # the climb ended with the top on the centre row
    assert est.top_ned_m[2] == pytest.approx(-tower.height, abs=0.05)
    assert tower.horizontal_distance(est.top_ned_m) < 0.5
    # both measurements in the report, the stand-off's the one reported; each sighting's row is the true one
    climb, refine = rep.measurements
    assert (climb.step, climb.used, refine.step, refine.used) == ("climb", True, "refine", True)
    assert est.height_m == pytest.approx(0.5 * (climb.height_m + refine.height_m), abs=1e-9)  # their mean
    assert climb.height_m == pytest.approx(tower.height, abs=0.05)
    assert climb.frames >= 20 and refine.frames == 2  # the rows fit over the climb; the stand-off's two sightings
    # the stand-off's depth fused into the EKF: its longitudinal distance now agrees with the truth
    (fused,) = [e for _, e in fl.events("measurement") if e.detail.startswith("EKF: the stand-off depth")]
    x_c = rep.estimate.ekf_x_c_m
    assert x_c is not None and x_c[0] == pytest.approx(tower.horizontal_distance(fl.pos), rel=0.01)
    for m in (climb, refine):
        assert m.high.alt_m - m.low.alt_m > 1.0 and m.low.stamp_s < m.high.stamp_s
        for sg in (m.low, m.high):
            i = int(np.argmin(np.abs(np.array(fl.stamps) - sg.stamp_s)))
            assert sg.alt_m == pytest.approx(-fl.poses[i][2], abs=0.05)
            row_true = CAM.fx * (tower.height - sg.alt_m) / tower.horizontal_distance(fl.poses[i])
            assert sg.row_px == pytest.approx(row_true, abs=0.6)
    # the stand-off: the configured distance (and margin) from the tower's axis, refine_dz_m above the tower's top (the
    # refinement's upper row is where the mission ends)
    for p in (rep.final_pos_ned_m, fl.pos):
        keep = fl.cfg.final.standoff_m + fl.cfg.final.depth_margin * est.depth_m  # the depth's margin added
        assert tower.horizontal_distance(p) == pytest.approx(keep, abs=1.0)
        assert -p[2] == pytest.approx(tower.height + fl.cfg.final.altitude_offset_m + fl.cfg.final.refine_dz_m,
                                      abs=0.5)
    # the approach's stop distance is the distance actually flown from the align pose
    i_stop, travelled = _approach_stop_distance(fl)
    i_app = fl.first_step_in("approach")
    flown = math.hypot(*(fl.poses[i_stop][:2] - fl.poses[i_app][:2]))
    assert travelled == pytest.approx(flown, abs=0.15)


# ------------------------------------------------------------------------------------------------ the tests
def test_nominal_mission_measures_the_tower_and_holds_the_standoff():
    fl = Flight([TOWER]).run()
    assert fl.steps() == ["hover", "detect", "align", "approach", "measure", "climb", "final_approach", "standoff",
                          "refine",
                          "done"]
    assert fl.done_at < MAX_STEPS
    _check_silent_after_done(fl)
    _check_measured(fl, TOWER)
    _check_envelope(fl)
    assert not fl.events("abort") and not fl.events("fault")
    rep = fl.reports()[0][1]
    assert rep.detections > 0 and rep.times_s["total"] == pytest.approx(fl.done_at * DT, abs=1e-6)


def test_no_target_scans_a_full_turn_then_aborts_without_climbing():
    cfg = load_mission()
    assert cfg.on_abort == "return"
    fl = Flight([], cfg=cfg).run()
    assert fl.steps() == ["hover", "detect", "scan", "abort"]
    _check_silent_after_done(fl)
    _check_envelope(fl)
    (i, rep), = fl.reports()
    assert not rep.success and fl.outputs[i].action is MissionAction.RETURN
    assert rep.estimate.height_m != rep.estimate.height_m  # NaN: nothing measured
    sps = [o.setpoint for o in fl.outputs if o.setpoint is not None]
    assert all(sp.pos_ned_m[2] == pytest.approx(-5.0, abs=1e-9) for sp in sps)
    assert all(math.hypot(sp.pos_ned_m[0], sp.pos_ned_m[1]) < 1e-9 for sp in sps)
    assert max(abs(p[2] + 5.0) for p in fl.poses) < 1e-9
    yaws = []
    for sp in sps:
        y = math.degrees(sp.yaw_rad)
        if not yaws or abs(wrap_pi(math.radians(y - yaws[-1]))) > 1e-6:
            yaws.append(y)
    steps = [math.degrees(wrap_pi(math.radians(b - a))) for a, b in zip(yaws, yaws[1:])]
    assert steps == pytest.approx([cfg.detect.scan_step_deg] * len(steps), abs=1e-6)
    assert len(steps) * cfg.detect.scan_step_deg == pytest.approx(360.0)  # a full turn, once


class _Cut:
    """Frames stop at the first frame step of the approach where the carrot is still moving (setpoint velocity) and
    the vehicle has flown more than ``after_m`` from the align pose (mid-way through the 32 m step: the carrot is
    far from its goal when the watchdog fires), for ``gap_s`` (or for ever)."""

    def __init__(self, gap_s: float | None, after_m: float = 35.0) -> None:
        self.gap_steps = None if gap_s is None else int(round(gap_s / DT))
        self.after_m = after_m
        self.k_cut: int | None = None

    def _now(self, fl: Flight) -> bool:
        if not fl.outputs or fl.outputs[-1].step != "approach":
            return False
        i_app = fl.first_step_in("approach")
        sp = fl.outputs[-1].setpoint
        return (sp is not None and float(np.linalg.norm(sp.vel_ned_mps)) > 1.0
                and math.hypot(*(fl.pos[:2] - fl.poses[i_app][:2])) > self.after_m)

    def __call__(self, fl: Flight, k: int) -> bool:
        if self.k_cut is None:
            if self._now(fl):
                self.k_cut = k
                return False
            return True
        return self.gap_steps is not None and k >= self.k_cut + self.gap_steps


def _check_gap_hold(fl: Flight, cut: _Cut, k_back: int | None) -> int:
    cfg = fl.cfg.safety
    last_frame = max(k for k in fl.frame_steps if k < cut.k_cut)
    (i_fault, e), = [(i, e) for i, e in fl.events("fault") if "camera" in e.detail]
    gap = fl.stamps[i_fault] - fl.stamps[last_frame]
    assert cfg.camera_lost_s - 1e-6 < gap <= cfg.camera_lost_s + DT + 1e-6
    end = k_back if k_back is not None else fl.done_at
    held = [fl.outputs[i].setpoint for i in range(i_fault, end)]
    assert all(sp is not None for sp in held)
    p0 = held[0].pos_ned_m
    for sp in held:
        np.testing.assert_array_equal(sp.pos_ned_m, p0)
        np.testing.assert_array_equal(sp.vel_ned_mps, 0.0)
    # the vehicle closes on the held point only (no motion towards the tower beyond it)
    d_hold = TOWER.horizontal_distance(p0)
    assert min(TOWER.horizontal_distance(fl.poses[i]) for i in range(i_fault, end)) >= d_hold - 1e-6
    assert fl.outputs[i_fault].step == "approach"
    return i_fault


def test_camera_loss_mid_approach_holds_then_aborts():
    cut = _Cut(None)
    fl = Flight([TOWER], frames_ok=cut).run()
    assert cut.k_cut is not None
    _check_silent_after_done(fl)
    _check_envelope(fl)
    _check_gap_hold(fl, cut, None)
    last_frame = max(k for k in fl.frame_steps if k < cut.k_cut)
    (i_abort, e), = fl.events("abort")
    gap = fl.stamps[i_abort] - fl.stamps[last_frame]
    assert fl.cfg.safety.camera_abort_s - 1e-6 < gap <= fl.cfg.safety.camera_abort_s + DT + 1e-6
    (i, rep), = fl.reports()
    assert i == i_abort and not rep.success and fl.outputs[i].action is MissionAction.RETURN
    assert fl.steps()[-1] == "abort" and "climb" not in fl.steps()


def test_camera_loss_mid_approach_clears_when_frames_return_and_the_mission_goes_on():
    cut = _Cut(5.0)
    fl = Flight([TOWER], frames_ok=cut).run()
    assert cut.k_cut is not None
    k_back = min(k for k in fl.frame_steps if k > cut.k_cut)  # the first frame step after the gap
    assert cut.k_cut + cut.gap_steps <= k_back < cut.k_cut + cut.gap_steps + FRAME_EVERY
    i_fault = _check_gap_hold(fl, cut, k_back)
    (i_clear, e), = fl.events("fault_cleared")
    assert i_clear == k_back > i_fault
    assert fl.steps() == ["hover", "detect", "align", "approach", "measure", "climb", "final_approach", "standoff",
                          "refine",
                          "done"]
    _check_silent_after_done(fl)
    _check_measured(fl, TOWER)
    _check_envelope(fl)


def test_pilot_takeover_ends_the_mission_at_once_without_commands():
    k_off: list[int] = []

    def offboard(fl: Flight, k: int) -> bool:
        if not k_off and fl.outputs and fl.outputs[-1].step == "climb" and float(np.linalg.norm(fl.vel)) > 0.5:
            k_off.append(k)
        return not k_off

    fl = Flight([TOWER], offboard=offboard).run()
    assert k_off
    k = k_off[0]
    assert fl.done_at == k
    out = fl.outputs[k]
    assert out.done and out.setpoint is None and out.action is MissionAction.NONE
    (i, rep), = fl.reports()
    assert i == k and not rep.success and "offboard" in rep.reason
    _check_silent_after_done(fl)
    assert all(o.action is MissionAction.NONE for o in fl.outputs)
    assert all(o.setpoint is not None for o in fl.outputs[fl.first_step_in("detect"):k])


def test_a_second_tower_in_view_after_detection_does_not_steal_the_target():
    # B: taller and nearer (its box twice A's), 25 deg left of A: the largest-box rule alone would pick it
    tower_b = Tower(90.0, -10.0, 40.0)

    def towers_at(fl: Flight, k: int) -> list[Tower]:
        step = fl.outputs[-1].step if fl.outputs else "hover"
        return [TOWER] if step in ("hover", "detect") else [TOWER, tower_b]

    fl = Flight([TOWER], towers_at=towers_at).run()
    # B was in view with a larger box than A's after the detection
    i_app = fl.first_step_in("approach")
    pose = Pose(0.0, fl.poses[i_app], np.zeros(3), _q_yaw(fl.yaws[i_app]), np.zeros(3))
    boxes = {d.h: d for d, _ in _see([TOWER, tower_b], pose)}
    assert len(boxes) == 2 and max(boxes) == _see([tower_b], pose)[0][0].h
    assert fl.steps() == ["hover", "detect", "align", "approach", "measure", "climb", "final_approach", "standoff",
                          "refine",
                          "done"]
    _check_silent_after_done(fl)
    _check_measured(fl, TOWER)
    assert tower_b.horizontal_distance(fl.pos) > 30.0
    _check_envelope(fl)


def test_a_top_point_that_jumps_to_another_contour_is_left_out():
    """During the refinement's climb the top point jumps 48 px aside and 10 px up, onto another contour, for 45
    frames (3.6 s; seen in a flight, where the EKF gated ten in a row, reset, and started again on the wrong
    contour 3 % long). Farther than ``final.top_gate_px`` from the measured top's projection, those frames reach
    neither the EKF nor a sighting: no reset, and the mission measures as in the nominal flight."""
    low = TOWER.height + load_mission().final.altitude_offset_m + 1.0
    jumped: list[int] = []

    class Jumpy(Flight):
        def frame(self, pose: Pose, k: int) -> FramePerception:
            fp = super().frame(pose, k)
            if self.mission.step_name == "refine" and fp.top_uv is not None and pose.altitude_m > low \
                    and len(jumped) < 45:
                jumped.append(k)
                fp = dataclasses.replace(fp, top_uv=(fp.top_uv[0] + 48.0, fp.top_uv[1] - 10.0))
            return fp

    fl = Jumpy([TOWER]).run()
    assert len(jumped) == 45
    assert fl.steps()[-3:] == ["standoff", "refine", "done"]
    _check_silent_after_done(fl)
    _check_measured(fl, TOWER)
    assert not fl.events("fault"), fl.events("fault")  # no EKF reset
    i = fl.outputs.index(next(o for o in fl.outputs if o.step == "done"))
    assert all(o.estimate is None or o.estimate.ekf_initialised for o in fl.outputs[fl.first_step_in("refine"):i])


class _LinkCut:
    """Telemetry lost for ``gap_s`` from the first step where ``when(fl)`` holds (the runtime's pause)."""

    def __init__(self, gap_s: float, when: Callable[[Flight], bool]) -> None:
        self.gap_steps = int(round(gap_s / DT))
        self.when = when
        self.k_cut: int | None = None

    def __call__(self, fl: Flight, k: int) -> bool:
        if self.k_cut is None and fl.outputs and self.when(fl):
            self.k_cut = k
        return self.k_cut is not None and k < self.k_cut + self.gap_steps


def _moving_in(step: str) -> Callable[[Flight], bool]:
    return lambda fl: (fl.outputs[-1].step == step and fl.outputs[-1].setpoint is not None
                       and float(np.linalg.norm(fl.outputs[-1].setpoint.vel_ned_mps)) > 1.0)


@pytest.mark.parametrize("step", ["approach", "climb", "final_approach"])
def test_link_lost_mid_step_resumes_from_where_the_vehicle_is_and_measures(step):
    """10 s without telemetry while the step's motion is under way (the autopilot's clock goes on): the first
    setpoint after it starts at the vehicle (the carrot does not jump to where it would have been; a final
    approach is planned again from here), the step's timeout paused for the gap, and the mission measures the tower
    as without the gap."""
    cut = _LinkCut(10.0, _moving_in(step))
    fl = Flight([TOWER], link_down=cut).run()
    assert cut.k_cut is not None and fl.paused_at == [cut.k_cut] and fl.restored_at == [cut.k_cut + cut.gap_steps]
    (i_res, e), = fl.events("resumed")
    assert fl.outputs[i_res].step == step and "10.0 s" in e.detail
    sp = fl.outputs[i_res].setpoint  # outputs are indexed from the steps the mission was stepped at
    assert sp is not None
    pos_back = fl.poses[i_res]
    assert float(np.linalg.norm(sp.pos_ned_m - pos_back)) <= fl.cfg.safety.max_speed_mps * 0.1 + 0.5
    assert not fl.events("abort") and not fl.events("timeout")
    assert fl.steps() == ["hover", "detect", "align", "approach", "measure", "climb", "final_approach", "standoff",
                          "refine", "done"]
    _check_silent_after_done(fl)
    _check_measured(fl, TOWER)
    _check_envelope(fl)


def test_link_lost_with_on_link_restored_abort_aborts_once_the_state_is_read_again():
    cfg = load_mission()
    cfg = cfg.model_copy(update={"safety": cfg.safety.model_copy(update={"on_link_restored": "abort"})})
    cut = _LinkCut(2.0, _moving_in("approach"))
    fl = Flight([TOWER], cfg=cfg, link_down=cut).run()
    (i_abort, e), = fl.events("abort")
    assert "telemetry was lost" in e.detail
    (i, rep), = fl.reports()
    assert i == i_abort and not rep.success and fl.outputs[i].action is MissionAction.RETURN
    assert fl.steps()[-1] == "abort" and "climb" not in fl.steps()
    _check_silent_after_done(fl)
