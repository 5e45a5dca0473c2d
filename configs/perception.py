"""Perception and localisation parameters (``configs/perception/*.yaml``): thresholds, windows, gates, noises.

One section per algorithm; see docs/perception.md for what each key does and the paper equation it tunes.
"""

from __future__ import annotations

from pydantic import Field, model_validator

from configs.loader import Strict, load_model




class EdgesConfig(Strict):
    """Masked Canny and the upper contour point (paper III.C climb stage, III.D seeding)."""

    blur_ksize: int = Field(ge=1, le=15)
    low_threshold: float | None = Field(ge=0.0, le=1000.0)
    high_threshold: float | None = Field(ge=0.0, le=1000.0)
    auto_sigma: float = Field(gt=0.0, lt=1.0)
    min_high_threshold: float = Field(ge=0.0, le=500.0)
    max_points: int = Field(ge=4, le=10000)
    grid_px: int = Field(ge=1, le=64)
    top_tolerance_px: float = Field(ge=0.0, le=50.0)
    horizon_above_px: float = Field(3.0, ge=0.0, le=50.0,
                                    description="looking down on the top: edges this far above the level line "
                                                "(the levelled centre row) are the horizon's")
    horizon_below_px: float = Field(8.0, ge=0.0, le=100.0,
                                    description="... and this far below it (the visible horizon dips below level)")

    @model_validator(mode="after")
    def _check(self) -> "EdgesConfig":
        if self.blur_ksize % 2 == 0:
            raise ValueError("blur_ksize must be odd")
        if (self.low_threshold is None) != (self.high_threshold is None):
            raise ValueError("give both low_threshold and high_threshold, or neither (median-derived)")
        if self.low_threshold is not None and self.low_threshold > self.high_threshold:  # type: ignore[operator]
            raise ValueError("low_threshold must not exceed high_threshold")
        return self


class MotionConfig(Strict):
    """Frame-difference motion detection, eq. (7), and its rotating / still hysteresis."""

    frame_gap: int = Field(ge=1, le=50)
    diff_threshold: int = Field(ge=1, le=254)
    max_shift_px: float = Field(ge=0.0, le=50.0)
    jitter_px: float = Field(ge=0.0, le=20.0)
    min_blob_px: int = Field(ge=1, le=10000)
    open_ksize: int = Field(ge=1, le=15)
    close_ksize: int = Field(ge=1, le=31)
    on_fraction: float = Field(gt=0.0, lt=1.0)
    off_fraction: float = Field(ge=0.0, lt=1.0)
    on_frames: int = Field(ge=1, le=100)
    off_frames: int = Field(ge=1, le=100)

    @model_validator(mode="after")
    def _check(self) -> "MotionConfig":
        if self.off_fraction > self.on_fraction:
            raise ValueError("off_fraction must not exceed on_fraction (hysteresis)")
        return self


class BladesConfig(Strict):
    """Blade kinematics fit, eq. (8)."""

    min_frames: int = Field(ge=3, le=10000)
    angle_bins: int = Field(ge=12, le=720)
    radius_percentile: float = Field(gt=0.0, le=100.0)
    min_radius_px: float = Field(gt=0.0, le=2000.0)
    residual_gate_deg: float = Field(gt=0.0, le=60.0)
    n_blades: int = Field(ge=1, le=8)


class TrackerConfig(Strict):
    """Pyramidal Lucas-Kanade and the 8-state constant-velocity box Kalman filter (paper III.D)."""

    win_px: int = Field(ge=5, le=101)
    max_level: int = Field(ge=0, le=8)
    max_iter: int = Field(ge=1, le=200)
    eps: float = Field(gt=0.0, le=1.0)
    fb_max_px: float = Field(gt=0.0, le=50.0)
    min_points: int = Field(ge=2, le=5000)
    refresh_fraction: float = Field(ge=0.0, le=1.0)
    ransac_px: float = Field(gt=0.0, le=50.0)
    max_coast_frames: int = Field(ge=0, le=1000)
    q_pos: float = Field(gt=0.0, le=1e6)
    q_area_rel: float = Field(gt=0.0, le=1e3)
    q_ratio: float = Field(gt=0.0, le=1e3)
    r_pos_px: float = Field(gt=0.0, le=100.0)
    r_area_rel: float = Field(gt=0.0, le=10.0)
    r_ratio: float = Field(gt=0.0, le=10.0)


class EkfConfig(Strict):
    """EKF localisation: process eq. (12), measurement eq. (4)."""

    pixel_sigma_px: float = Field(gt=0.0, le=100.0)
    velocity_sigma_mps: float = Field(ge=0.0, le=10.0)
    gyro_sigma_radps: float = Field(ge=0.0, le=1.0)
    depth_sigma_rel: float = Field(gt=0.0, le=10.0)
    depth_row_sigma_px: float = Field(gt=0.0, le=100.0)
    gate_chi2: float = Field(gt=0.0, le=1e4)
    min_depth_m: float = Field(gt=0.0, le=100.0)
    max_depth_m: float = Field(gt=1.0, le=1e6)
    max_dt_s: float = Field(gt=0.0, le=10.0)
    max_gap_s: float = Field(gt=0.0, le=3600.0)
    reset_after_gated: int = Field(ge=1, le=10000)
    parallax_min_mps: float = Field(ge=0.0, le=10.0)
    parallax_full_mps: float = Field(gt=0.0, le=20.0)

    @model_validator(mode="after")
    def _check(self) -> "EkfConfig":
        if self.parallax_full_mps <= self.parallax_min_mps:
            raise ValueError("parallax_full_mps must exceed parallax_min_mps")
        return self


class ServoConfig(Strict):
    """Lambda estimation, eqs. (9)-(10); the eq. (11) step's bound is the mission's ``turbine.servo_max_step_m``."""

    lambda_m_steps: int = Field(ge=1, le=100)
    lambda_rel_tol: float = Field(gt=0.0, le=1.0)
    min_dz_m: float = Field(gt=0.0, le=10.0)


class PerceptionConfig(Strict):
    """All sections are required: the defaults live in ``configs/perception/default.yaml`` only."""

    edges: EdgesConfig
    motion: MotionConfig
    blades: BladesConfig
    tracker: TrackerConfig
    ekf: EkfConfig
    servo: ServoConfig


def load_perception(path: str = "default") -> PerceptionConfig:
    """Load ``configs/perception/<path>.yaml`` (or a file path)."""
    return load_model(PerceptionConfig, path, kind="perception")
