"""Vehicle configuration (``configs/vehicle/*.yaml``): mass, inertia, rotor geometry, motor and contact figures.

Every figure of the airframe is written once, in the YAML file; the JSBSim model and the mixer derive from it.
Body frame FRD (x forward, y right, z down), SI units. Rotors in PX4 quad-X order: 0 front-right (ccw),
1 rear-left (ccw), 2 front-left (cw), 3 rear-right (cw).
"""

from __future__ import annotations

import math

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from configs.loader import load_model

# Direction of each rotor's position on the diagonals (forward, right) in quad-X order, and its spin:
# +1 = counter-clockwise seen from above (reaction torque nose-right, +z body).
QUADX_DIAGONALS = ((1.0, 1.0), (-1.0, -1.0), (1.0, -1.0), (-1.0, 1.0))
QUADX_SPIN_CCW = (1.0, 1.0, -1.0, -1.0)


class Inertia(BaseModel):
    """Principal moments of inertia about the CG (kg m^2); products of inertia are zero (symmetric frame)."""

    model_config = ConfigDict(extra="forbid")

    xx: float = Field(gt=0.0, le=10.0)
    yy: float = Field(gt=0.0, le=10.0)
    zz: float = Field(gt=0.0, le=10.0)


class VehicleConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")

    name: str = Field(min_length=1, pattern=r"^[A-Za-z0-9_]+$")
    mass_kg: float = Field(gt=0.05, le=50.0)
    inertia_kgm2: Inertia
    arm_length_m: float = Field(gt=0.02, le=2.0)
    rotor_height_m: float = Field(0.0, ge=-0.5, le=0.5)
    motor_thrust_max_n: float = Field(gt=0.0, le=500.0)
    motor_time_constant_s: float = Field(gt=0.001, le=0.5)
    yaw_torque_coeff_m: float = Field(gt=0.0, le=0.2)
    drag_area_m2: float = Field(ge=0.0, le=5.0)
    drag_coeff: float = Field(ge=0.0, le=3.0)
    rate_damping_nms: float = Field(ge=0.0, le=1.0)
    foot_half_span_m: float = Field(gt=0.01, le=2.0)
    foot_depth_m: float = Field(gt=0.01, le=2.0)
    foot_spring_npm: float = Field(gt=10.0, le=1.0e6)
    foot_damping_nspm: float = Field(ge=0.0, le=1.0e4)
    foot_static_friction: float = Field(0.8, ge=0.0, le=2.0)
    foot_dynamic_friction: float = Field(0.5, ge=0.0, le=2.0)

    @model_validator(mode="after")
    def _check(self) -> "VehicleConfig":
        if 4.0 * self.motor_thrust_max_n <= self.mass_kg * 9.81:
            raise ValueError("motor_thrust_max_n: four rotors cannot lift the mass (need 4*Tmax > m*g)")
        if self.foot_dynamic_friction > self.foot_static_friction:
            raise ValueError("foot_dynamic_friction must not exceed foot_static_friction")
        return self

    @property
    def rotor_pos_frd_m(self) -> np.ndarray:
        """(4, 3) rotor hub positions in body FRD about the CG, quad-X order."""
        d = self.arm_length_m / math.sqrt(2.0)
        return np.array([[fx * d, fy * d, -self.rotor_height_m] for fx, fy in QUADX_DIAGONALS])

    @property
    def rotor_spin_ccw(self) -> np.ndarray:
        """(4,) +1 for counter-clockwise rotors (positive yaw reaction), -1 for clockwise."""
        return np.array(QUADX_SPIN_CCW)

    @property
    def foot_pos_frd_m(self) -> np.ndarray:
        """(4, 3) contact points in body FRD (FR, RL, FL, RR)."""
        f = self.foot_half_span_m
        return np.array([[fx * f, fy * f, self.foot_depth_m] for fx, fy in QUADX_DIAGONALS])

    @property
    def inertia_diag_kgm2(self) -> np.ndarray:
        return np.array([self.inertia_kgm2.xx, self.inertia_kgm2.yy, self.inertia_kgm2.zz])

    def static_sink_m(self, g_mps2: float = 9.80665) -> float:
        """Spring compression of the feet at rest: m g / (4 k)."""
        return self.mass_kg * g_mps2 / (4.0 * self.foot_spring_npm)

    def hover_thrust_norm(self, g_mps2: float = 9.80665) -> float:
        """Collective thrust share of maximum (0..1) that balances weight: m g / (4 Tmax) (PX4 MPC_THR_HOVER)."""
        return self.mass_kg * g_mps2 / (4.0 * self.motor_thrust_max_n)


def load_vehicle(name: str = "quadx") -> VehicleConfig:
    """Load ``configs/vehicle/<name>.yaml`` (or a file path) and validate it."""
    return load_model(VehicleConfig, name, kind="vehicle")
