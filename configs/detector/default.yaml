# Detector (YOLO-style, anchor-free, DFL) and ActivePerceptionNet defaults. See docs/detector.md.
classes: [wind_turbine, electric_tower]
weights: detector.pt
model:
  reg_max: 8            # DFL bins per side: distances up to 7 strides (224 px at stride 32)
  widths: [16, 24, 48, 64, 96]   # stem, /4, /8, /16, /32 channels
  depths: [1, 1, 1, 1]  # bottlenecks per C2f block
  neck_width: 32
  head_width: 32
inference:
  input_width: 384      # 640x480 -> 384x288 (scale 0.6, no padding); 320x256 missed more small objects
  input_height: 288
  conf_thres: 0.25
  iou_thres: 0.5
  max_det: 50
  min_std: 2.0
  resize: area          # letterbox interpolation: area (mAP 0.935 / 0.729 on 1500 fresh images) or linear (0.933 / 0.725, 1.3-2 ms faster a frame)
  backend: onnxruntime  # or torch; runs detector.onnx (python -m companion.perception.detector.export): measured faster on 1 thread; torch if it cannot load
train:
  epochs: 42            # from scratch on the whole 384x288 input: 43 min on 2 CPU cores (model card step 9; not the shipped weights)
  batch: 16
  lr: 0.002
  weight_decay: 0.0005
  warmup_epochs: 1.0
  ema_decay: 0.999
  val_every: 5
  box_gain: 7.5
  cls_gain: 0.5
  dfl_gain: 1.5
  topk: 10
  crop: null             # or [w, h]: train on windows of the input (objects keep their pixel scale), cheaper per step
  full_size_epochs: 4    # with crop: the last epochs on the whole input (batch/4, a quarter of the images)
  augment:
    hsv_h: 0.015
    hsv_s: 0.5
    hsv_v: 0.35
    flip_lr: 0.5
    scale: 0.35
    translate: 0.1
    blur: 0.1
    noise: 0.2
dataset:
  split: [0.70, 0.15, 0.15]
  empty_share: 0.10
  min_box_px: 4.0
  distance_min_m: 30.0
  distance_max_m: 400.0
apnet:
  crop: 32
  epochs: 60
  batch: 64
  lr: 0.001
  peak_prominence: 0.002
  peak_min_separation_s: 0.3
  min_peak_to_trough: 0.01
