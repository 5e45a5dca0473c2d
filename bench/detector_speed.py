"""Detector speed: parameters, FLOPs, median/p90 ms per 640x480 frame on N CPU threads, pre-processing
(letterbox) and NMS included, for the shipped weights (or --weights) and for other input sizes.

    .venv/bin/python bench/detector_speed.py [--weights W] [--threads 2] [--frames 100] [--sizes 320x256,384x288,640x480]

Frames: a rendered scene of the paper world if the renderer works, else a synthetic frame. Prints a table.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np
import torch
from torch.utils.flop_counter import FlopCounterMode

os.environ.setdefault("JSBSIM_DEBUG", "0")


def frame() -> tuple[np.ndarray, str]:
    try:
        from configs.camera import load_camera
        from configs.world import load_world
        from sitl.camera.renderer import Renderer

        with Renderer(load_world("paper"), load_camera()) as r:
            return r.render(np.array([0.0, 0, -20]), np.array([1.0, 0, 0, 0]), 0.0).rgb, "rendered paper world"
    except Exception as exc:  # noqa: BLE001 - a bench must still run without EGL
        from companion.training.synthetic import draw_scene

        return draw_scene(np.random.default_rng(0))[0], f"synthetic ({type(exc).__name__})"


def time_detect(det, img: np.ndarray, n: int) -> tuple[float, float, float, float]:
    """Median and p90 total ms, and median ms of the network alone and of pre+NMS."""
    for _ in range(10):
        det.detect(img)
    tot, net = [], []
    from companion.perception.detector.letterbox import letterbox

    w, h = det.input_wh
    lb, _ = letterbox(img, w, h)
    x = torch.from_numpy(lb[None]).permute(0, 3, 1, 2).float().div(255)
    for _ in range(n):
        t0 = time.perf_counter()
        det.detect(img)
        t1 = time.perf_counter()
        with torch.inference_mode():
            det.model(x)
        t2 = time.perf_counter()
        tot.append((t1 - t0) * 1e3)
        net.append((t2 - t1) * 1e3)
    tot, net = np.array(tot), np.array(net)
    return float(np.median(tot)), float(np.percentile(tot, 90)), float(np.median(net)), float(np.median(tot) - np.median(net))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--weights", default=None)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--frames", type=int, default=100)
    ap.add_argument("--sizes", default="320x256,384x288,640x480")
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    from companion.perception.detector.infer import Detector
    from companion.perception.detector.model import YoloDetector, count_params

    img, src = frame()
    base = Detector.load(a.weights)
    print(f"frame: 640x480 ({src}); torch {torch.__version__}, {a.threads} threads; weights: {a.weights or 'shipped'}")
    print(f"{'input':>9} {'params':>8} {'GFLOPs':>7} {'median ms':>10} {'p90 ms':>7} {'net ms':>7} {'pre+NMS ms':>10} {'dets':>5}")
    for s in a.sizes.split(","):
        w, h = (int(v) for v in s.split("x"))
        if (w, h) == tuple(base.input_wh):
            det = base
        else:  # same architecture at another input size (timing only)
            m = YoloDetector(base.spec)
            m.load_state_dict(YoloDetector(base.spec).state_dict())
            det = Detector(m, base.classes, (w, h), conf_thres=base.conf_thres)
        x = torch.rand(1, 3, h, w)
        with FlopCounterMode(display=False) as fc, torch.inference_mode():
            det.model(x)
        gflops = fc.get_total_flops() / 1e9
        med, p90, net, rest = time_detect(det, img, a.frames)
        n_det = len(base.detect(img)) if det is base else -1
        print(f"{s:>9} {count_params(det.model):>8} {gflops:>7.3f} {med:>10.2f} {p90:>7.2f} {net:>7.2f} {rest:>10.2f} {n_det if n_det >= 0 else '-':>5}")
    print("(FLOPs counted by torch.utils.flop_counter, multiply-add = 2 FLOPs, BN folded; "
          "two one-class models, as the paper ran, would cost about twice the network time: one two-class model is shipped)")


if __name__ == "__main__":
    main()
