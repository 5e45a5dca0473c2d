"""Control and planning configuration (``configs/control/*.yaml``), validated with pydantic via ``load_model``.

Sections: ``control`` (geometric controller, output mode, thrust and tilt limits), ``hover_thrust_estimator``,
``hover_pid``, ``planning``. Gains act on accelerations (m/s^2 per m, per m/s, per m*s). Keys in degrees end in
``_deg``; the models expose radians.
"""

from __future__ import annotations

import math
from typing import Literal

from pydantic import ConfigDict, Field, model_validator

from configs.loader import Strict, load_model

Vec3 = tuple[float, float, float]


class _Strict(Strict):
    model_config = ConfigDict(extra="forbid", frozen=True)  # control configs are also immutable


def _positive3(v: Vec3, name: str, allow_zero: bool = False) -> None:
    for x in v:
        if not math.isfinite(x) or x < 0.0 or (x == 0.0 and not allow_zero):
            raise ValueError(f"{name} entries must be {'>= 0' if allow_zero else '> 0'} and finite, got {list(v)}")


class GeometricControlConfig(_Strict):
    output: Literal["attitude", "position"] = Field("attitude", description="SET_ATTITUDE_TARGET or LOCAL_NED")
    hover_thrust: float = Field(0.46, gt=0.05, lt=0.95, description="normalised hover thrust (PX4 MPC_THR_HOVER)")
    use_hover_thrust_estimate: bool = True
    thrust_min: float = Field(0.12, ge=0.0, le=0.5)
    thrust_max: float = Field(0.9, gt=0.3, le=1.0)
    tilt_max_deg: float = Field(35.0, gt=1.0, le=60.0)
    kp_tnb: Vec3 = Field((4.0, 6.0, 6.0), description="position gains on tangent, normal, binormal (1/s^2)")
    kv_tnb: Vec3 = Field((3.5, 4.5, 4.5), description="velocity gains on tangent, normal, binormal (1/s)")
    ki: float = Field(0.5, ge=0.0, le=10.0, description="integral gain on the world position error (1/s^3)")
    position_kp_tnb: Vec3 = Field((0.6, 0.6, 0.6), description="position output: t/n/b error -> velocity "
                                  "feed-forward correction (1/s), on top of the autopilot's own position loop")
    position_correction_max_mps: float = Field(1.0, ge=0.0, le=5.0)
    integral_limit_mps2: float = Field(1.5, ge=0.0, le=5.0)
    rates_ff: bool = True
    rate_ff_max_deg_s: float = Field(90.0, gt=0.0, le=720.0)
    yaw_rate_max_deg_s: float = Field(45.0, gt=0.0, le=360.0)
    frenet_min_speed_mps: float = Field(0.3, gt=0.0, le=5.0)

    @model_validator(mode="after")
    def _check(self) -> "GeometricControlConfig":
        _positive3(self.kp_tnb, "kp_tnb")
        _positive3(self.kv_tnb, "kv_tnb")
        _positive3(self.position_kp_tnb, "position_kp_tnb", allow_zero=True)
        if not self.thrust_min < self.hover_thrust < self.thrust_max:
            raise ValueError(f"need thrust_min < hover_thrust < thrust_max, got {self.thrust_min}, "
                             f"{self.hover_thrust}, {self.thrust_max}")
        return self

    @property
    def tilt_max_rad(self) -> float:
        return math.radians(self.tilt_max_deg)


class HoverThrustEstimatorConfig(_Strict):
    initial_std: float = Field(0.05, gt=0.0, le=0.5, description="1-sigma of the initial hover thrust")
    process_std_per_sqrt_s: float = Field(0.003, gt=0.0, le=0.5, description="random-walk drift of hover thrust")
    accel_std_mps2: float = Field(1.0, gt=0.0, le=20.0, description="specific-force measurement noise")
    gate_sigma: float = Field(4.0, gt=1.0, le=100.0, description="innovations beyond this many sigma are rejected")
    min: float = Field(0.1, gt=0.0, lt=1.0)
    max: float = Field(0.8, gt=0.0, le=1.0)
    min_thrust_for_update: float = Field(0.15, ge=0.0, le=1.0, description="no update at lower commands (ground)")


class HoverPidConfig(_Strict):
    kp: Vec3 = Field((3.0, 3.0, 16.0), description="1/s^2, NED axes")
    ki: Vec3 = Field((0.3, 0.3, 1.0), description="1/s^3")
    kd: Vec3 = Field((3.5, 3.5, 8.0), description="1/s (on the measured velocity)")
    integral_limit_mps2: Vec3 = (1.0, 1.0, 2.0)
    integral_band_m: Vec3 = Field((0.15, 0.15, 0.1), description="integrate only while |error| is within this")
    accel_limit_mps2: Vec3 = (3.0, 3.0, 4.0)

    @model_validator(mode="after")
    def _check(self) -> "HoverPidConfig":
        _positive3(self.kp, "kp")
        for name in ("ki", "kd", "integral_limit_mps2", "integral_band_m"):
            _positive3(getattr(self, name), name, allow_zero=True)
        _positive3(self.accel_limit_mps2, "accel_limit_mps2")
        return self


class OsqpConfig(_Strict):
    eps_abs: float = Field(1e-6, gt=0.0, le=1e-2)
    eps_rel: float = Field(1e-6, gt=0.0, le=1e-2)
    max_iter: int = Field(4000, ge=10, le=1000000)
    polish: bool = True


class PlanningConfig(_Strict):
    v_cruise_mps: float = Field(3.0, gt=0.0, le=20.0)
    v_max_xy_mps: float = Field(5.0, gt=0.0, le=20.0)
    v_max_up_mps: float = Field(3.0, gt=0.0, le=8.0, description="PX4 MPC_Z_VEL_MAX_UP")
    v_max_down_mps: float = Field(1.5, gt=0.0, le=4.0, description="PX4 MPC_Z_VEL_MAX_DN")
    a_max_xy_mps2: float = Field(5.0, gt=0.0, le=15.0, description="PX4 MPC_ACC_HOR_MAX")
    a_max_up_mps2: float = Field(4.0, gt=0.0, le=15.0, description="PX4 MPC_ACC_UP_MAX")
    a_max_down_mps2: float = Field(3.0, gt=0.0, le=15.0, description="PX4 MPC_ACC_DOWN_MAX")
    accel_margin: float = Field(0.5, gt=0.0, le=1.0, description="plan to at most this share of the a limits")
    speed_margin: float = Field(0.9, gt=0.0, le=1.0)
    samples_per_segment: int = Field(5, ge=2, le=50)
    xy_directions: int = Field(4, ge=2, le=32, description="polygon of 2*n sides for the horizontal bounds")
    continuity: Literal[1, 2] = 1
    min_segment_m: float = Field(0.01, gt=0.0, le=1.0)
    max_timing_iterations: int = Field(8, ge=1, le=50)
    osqp: OsqpConfig = OsqpConfig()

    def to_params(self):  # -> companion.planning.planner.PlannerParams
        """The planner's pure-parameter form."""
        from companion.planning.planner import PlannerParams
        from companion.planning.qp import Bounds, OsqpSettings

        b = Bounds(self.v_max_xy_mps, self.v_max_up_mps, self.v_max_down_mps, self.a_max_xy_mps2,
                   self.a_max_up_mps2, self.a_max_down_mps2, self.samples_per_segment, self.xy_directions)
        o = OsqpSettings(self.osqp.eps_abs, self.osqp.eps_rel, self.osqp.max_iter, self.osqp.polish)
        return PlannerParams(self.v_cruise_mps, b, self.accel_margin, self.speed_margin, self.min_segment_m,
                             self.continuity, self.max_timing_iterations, o)


class ControlConfigFile(_Strict):
    """The whole ``configs/control/<name>.yaml``."""

    control: GeometricControlConfig = GeometricControlConfig()
    hover_thrust_estimator: HoverThrustEstimatorConfig = HoverThrustEstimatorConfig()
    hover_pid: HoverPidConfig = HoverPidConfig()
    planning: PlanningConfig = PlanningConfig()

    @model_validator(mode="after")
    def _check(self) -> "ControlConfigFile":
        h = self.hover_thrust_estimator
        if not h.min < self.control.hover_thrust < h.max:
            raise ValueError(f"hover_thrust_estimator range [{h.min}, {h.max}] must contain control.hover_thrust "
                             f"{self.control.hover_thrust}")
        return self


def load_control_config(path: str = "default") -> ControlConfigFile:
    """Load ``configs/control/<path>.yaml`` (or a file path); errors name file, key and allowed range."""
    return load_model(ControlConfigFile, path, kind="control")
