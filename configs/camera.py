"""Camera configuration (``configs/camera/*.yaml``): pinhole intrinsics and the mount (camera = body FRD).

The camera frame coincides with the body frame (paper Remark 1): optical axis = body x (forward), image u to the
right (body y), image v down (body z). Pinhole, eq. (4): ``u = cx + fx*y_c/x_c``, ``v = cy + fy*z_c/x_c``.
"""

from __future__ import annotations

import math

from pydantic import BaseModel, ConfigDict, Field, ValidationInfo, field_validator, model_validator

from configs.loader import load_model


class CameraConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")

    width: int = Field(640, ge=16, le=4096)
    height: int = Field(480, ge=16, le=4096)
    hfov_deg: float = Field(90.0, gt=10.0, lt=170.0, description="horizontal field of view")
    cx: float | None = Field(None, description="principal point u (px); default width/2")
    cy: float | None = Field(None, description="principal point v (px); default height/2")
    rate_hz: float = Field(12.5, gt=0.0, le=60.0, description="frame rate (the paper's 80 ms period)")
    near_m: float = Field(0.5, gt=0.0, le=10.0)
    far_m: float = Field(3000.0, gt=10.0, le=50000.0)

    @field_validator("cx", "cy")
    @classmethod
    def _inside(cls, v: float | None, info: ValidationInfo) -> float | None:
        size = info.data.get("width" if info.field_name == "cx" else "height")
        if v is not None and size is not None and not (0.0 <= v <= size):
            raise ValueError(f"the principal point must lie inside the image: 0 <= {info.field_name} <= {size}")
        return v

    @field_validator("far_m")
    @classmethod
    def _far(cls, v: float, info: ValidationInfo) -> float:
        near = info.data.get("near_m")
        if near is not None and v <= near:
            raise ValueError(f"far_m must exceed near_m = {near}")
        return v

    @model_validator(mode="after")
    def _defaults(self) -> "CameraConfig":
        if self.cx is None:
            self.cx = self.width / 2.0
        if self.cy is None:
            self.cy = self.height / 2.0
        return self

    @property
    def fx(self) -> float:
        """Focal length in pixels from the horizontal field of view: ``fx = (w/2) / tan(hfov/2)``."""
        return (self.width / 2.0) / math.tan(math.radians(self.hfov_deg) / 2.0)

    @property
    def fy(self) -> float:
        """Square pixels: ``fy = fx``."""
        return self.fx


def load_camera(path: str = "default") -> CameraConfig:
    """Load ``configs/camera/<path>.yaml`` (or a file path)."""
    return load_model(CameraConfig, path, kind="camera")
