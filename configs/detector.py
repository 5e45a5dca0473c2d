"""Detector and ActivePerceptionNet configuration (``configs/detector/*.yaml``): architecture, inference
thresholds, training hyper-parameters, augmentations and dataset generation. Defaults live in the YAML file."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from configs.loader import Strict, load_model




class ModelCfg(Strict):
    reg_max: int = Field(8, ge=2, le=32, description="DFL bins per side")
    widths: list[int] = Field(min_length=5, max_length=5)
    depths: list[int] = Field(min_length=4, max_length=4)
    neck_width: int = Field(ge=8, le=512)
    head_width: int = Field(ge=8, le=512)


class InferenceCfg(Strict):
    input_width: int = Field(320, ge=64, le=1280, multiple_of=32)
    input_height: int = Field(256, ge=64, le=1280, multiple_of=32)
    conf_thres: float = Field(0.25, gt=0.0, lt=1.0)
    iou_thres: float = Field(0.5, gt=0.0, lt=1.0)
    max_det: int = Field(50, ge=1, le=1000)
    min_std: float = Field(2.0, ge=0.0, le=50.0, description="frames whose grey-level std is below this are blank")
    resize: Literal["area", "linear"] = Field(
        "area",
        description="letterbox interpolation where the frame shrinks: area (averaging, what the shipped weights were "
        "trained on) or linear (bilinear: 3-4x faster at a 0.6 scale, 0.2-0.4 points of mAP lower on fresh worlds)",
    )
    backend: Literal["onnxruntime", "torch"] = Field(
        "onnxruntime",
        description="what runs the network: onnxruntime (the ONNX export beside the weights, checked against their "
        "sha256; falls back to torch with a warning if it cannot run) or torch (the fused torch model)",
    )


class AugmentCfg(Strict):
    hsv_h: float = Field(0.015, ge=0.0, le=0.5)
    hsv_s: float = Field(0.5, ge=0.0, le=1.0)
    hsv_v: float = Field(0.35, ge=0.0, le=1.0)
    flip_lr: float = Field(0.5, ge=0.0, le=1.0)
    scale: float = Field(0.35, ge=0.0, le=0.9, description="random zoom in [1-scale, 1+scale]")
    translate: float = Field(0.1, ge=0.0, le=0.5)
    blur: float = Field(0.1, ge=0.0, le=1.0, description="probability of a Gaussian blur")
    noise: float = Field(0.2, ge=0.0, le=1.0, description="probability of Gaussian pixel noise")


class TrainCfg(Strict):
    epochs: int = Field(40, ge=1, le=1000)
    batch: int = Field(32, ge=1, le=512)
    lr: float = Field(2e-3, gt=0.0, le=1.0)
    weight_decay: float = Field(5e-4, ge=0.0, le=0.1)
    warmup_epochs: float = Field(1.0, ge=0.0, le=20.0)
    ema_decay: float = Field(0.999, ge=0.0, lt=1.0)
    val_every: int = Field(5, ge=1, le=100)
    box_gain: float = Field(7.5, ge=0.0)
    cls_gain: float = Field(0.5, ge=0.0)
    dfl_gain: float = Field(1.5, ge=0.0)
    topk: int = Field(10, ge=1, le=64)
    crop: tuple[int, int] | None = Field(None, description="train on random (w, h) windows of the input; None = full")
    full_size_epochs: int = Field(0, ge=0, le=100, description="last epochs on the full input (batch / 4)")
    augment: AugmentCfg

    @model_validator(mode="after")
    def _crop(self) -> "TrainCfg":
        if self.crop is not None and (self.crop[0] % 32 or self.crop[1] % 32 or min(self.crop) < 64):
            raise ValueError("crop sides must be multiples of 32, at least 64")
        return self


class DatasetCfg(Strict):
    split: list[float] = Field(min_length=3, max_length=3, description="train/val/test shares")
    empty_share: float = Field(0.1, ge=0.0, le=0.5)
    min_box_px: float = Field(4.0, ge=1.0, le=100.0, description="truth boxes smaller than this are dropped")
    distance_min_m: float = Field(30.0, gt=0.0)
    distance_max_m: float = Field(400.0, gt=0.0)

    @model_validator(mode="after")
    def _check(self) -> "DatasetCfg":
        if abs(sum(self.split) - 1.0) > 1e-6 or min(self.split) <= 0:
            raise ValueError("split must be three positive shares summing to 1")
        if self.distance_max_m <= self.distance_min_m:
            raise ValueError("distance_max_m must exceed distance_min_m")
        return self


class ApnetCfg(Strict):
    crop: int = Field(32, ge=8, le=256, description="input crop side (paper: 32)")
    epochs: int = Field(60, ge=1, le=2000)
    batch: int = Field(64, ge=1, le=4096)
    lr: float = Field(1e-3, gt=0.0, le=1.0)
    peak_prominence: float = Field(0.002, ge=0.0, le=1.0, description="minimum prominence of a confidence peak")
    peak_min_separation_s: float = Field(0.3, ge=0.0, le=60.0)
    min_peak_to_trough: float = Field(0.01, ge=0.0, le=1.0, description="below: confidence is not periodic")
    calib_window_s: float = Field(7.0, gt=0.0, le=120.0, description="hover recorded to calibrate at a viewpoint")
    calib_steps: int = Field(400, ge=1, le=100000, description="fine-tuning steps of the calibration")
    calib_lr: float = Field(1e-3, gt=0.0, le=1.0)
    calib_batch: int = Field(32, ge=1, le=4096)
    min_period_s: float = Field(0.5, gt=0.0, le=60.0, description="shortest blade period looked for (40 rpm)")
    max_period_s: float = Field(3.5, gt=0.0, le=60.0, description="longest blade period looked for (5.7 rpm)")

    @model_validator(mode="after")
    def _window_covers_two_periods(self) -> "ApnetCfg":
        if self.max_period_s <= self.min_period_s:
            raise ValueError("max_period_s must exceed min_period_s")
        if self.calib_window_s < 2 * self.max_period_s:
            raise ValueError(f"calib_window_s {self.calib_window_s} must cover two of the longest blade periods "
                             f"(2 x max_period_s = {2 * self.max_period_s})")
        return self


class DetectorConfig(Strict):
    classes: list[str] = Field(min_length=1, max_length=16)
    weights: str = Field(description="weights file, relative to companion/perception/weights/ or absolute")
    model: ModelCfg
    inference: InferenceCfg
    train: TrainCfg
    dataset: DatasetCfg
    apnet: ApnetCfg


def load_detector_config(path: str = "default") -> DetectorConfig:
    """Load ``configs/detector/<path>.yaml`` (or a file path)."""
    return load_model(DetectorConfig, path, kind="detector")
