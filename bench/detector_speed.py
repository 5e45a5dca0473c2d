"""Detector speed: parameters, FLOPs, median/p90 ms per 640x480 frame on N CPU threads, pre-processing
(letterbox), decode and NMS included, for the shipped weights (or --weights) and for other input sizes, one row
per inference backend (torch, onnxruntime).

    .venv/bin/python bench/detector_speed.py [--weights W] [--threads 2] [--frames 100] [--sizes 320x256,384x288,640x480]
                                             [--backend torch onnxruntime]

Frames: a rendered scene of the paper world if the renderer works, else a synthetic frame. The backends of one
input size are timed alternately, frame by frame, in this one process (a load on the machine hits both alike).
Other input sizes use untrained weights of the same architecture (timing only), exported to a temporary ONNX file
for the onnxruntime rows (needs the ``onnx`` package; without it those rows are left out). Prints a table.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
from torch.utils.flop_counter import FlopCounterMode

from companion.perception.detector.letterbox import letterbox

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


def time_detect(dets: list, img: np.ndarray, n: int) -> list[tuple[float, float, float, float]]:
    """Per detector: median and p90 total ms, and median ms of the network alone and of the rest (letterbox,
    /255 and CHW, decode, NMS, box mapping). The detectors are timed alternately, frame by frame."""
    for det in dets:
        for _ in range(10):
            det.detect(img)
    xs = []
    for det in dets:
        lb, _ = letterbox(img, *det.input_wh)
        xs.append(np.ascontiguousarray(lb.transpose(2, 0, 1)[None], dtype=np.float32) / np.float32(255.0))
    tot: list[list[float]] = [[] for _ in dets]
    net: list[list[float]] = [[] for _ in dets]
    for _ in range(n):
        for k, det in enumerate(dets):
            t0 = time.perf_counter()
            det.detect(img)
            t1 = time.perf_counter()
            det.network(xs[k])
            t2 = time.perf_counter()
            tot[k].append((t1 - t0) * 1e3)
            net[k].append((t2 - t1) * 1e3)
    out = []
    for t, m in zip(tot, net):
        t, m = np.array(t), np.array(m)
        out.append((float(np.median(t)), float(np.percentile(t, 90)), float(np.median(m)), float(np.median(t) - np.median(m))))
    return out


def detectors(weights: str | None, wh: tuple[int, int], backends: list[str], base, tmp: Path) -> list:
    """One detector per backend at input size ``wh`` (the shipped weights at their size, else untrained ones)."""
    from companion.perception.detector.infer import Detector, save_weights
    from companion.perception.detector.model import YoloDetector

    if wh == tuple(base.input_wh):
        return [Detector.load(weights, backend=b) for b in backends]
    pt = tmp / f"untrained_{wh[0]}x{wh[1]}.pt"
    save_weights(pt, YoloDetector(base.spec), base.classes, wh, {"note": "untrained, timing only"})
    out = []
    for b in backends:
        if b == "onnxruntime":
            try:
                from companion.perception.detector.export import export_onnx

                export_onnx(pt)
            except RuntimeError as exc:
                print(f"  {wh[0]}x{wh[1]} onnxruntime left out: {exc}")
                continue
        out.append(Detector.load(pt, backend=b))
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--weights", default=None)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--frames", type=int, default=100)
    ap.add_argument("--sizes", default="320x256,384x288,640x480")
    ap.add_argument("--backend", nargs="+", default=["torch", "onnxruntime"], choices=["torch", "onnxruntime"])
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    from companion.perception.detector.infer import Detector
    from companion.perception.detector.model import count_params

    img, src = frame()
    base = Detector.load(a.weights, backend="torch")
    print(f"frame: 640x480 ({src}); torch {torch.__version__}, {a.threads} threads; weights: {a.weights or 'shipped'}")
    print(f"{'input':>9} {'backend':>12} {'params':>8} {'GFLOPs':>7} {'median ms':>10} {'p90 ms':>7} {'net ms':>7} "
          f"{'pre+post ms':>11} {'pre+post %':>10} {'dets':>5}")
    with tempfile.TemporaryDirectory() as tmp:
        for s in a.sizes.split(","):
            w, h = (int(v) for v in s.split("x"))
            dets = detectors(a.weights, (w, h), a.backend, base, Path(tmp))
            if not dets:
                continue
            with FlopCounterMode(display=False) as fc, torch.inference_mode():
                dets[0].model(torch.rand(1, 3, h, w))
            gflops = fc.get_total_flops() / 1e9
            shipped = (w, h) == tuple(base.input_wh)
            for det, (med, p90, net, rest) in zip(dets, time_detect(dets, img, a.frames)):
                n_det = str(len(det.detect(img))) if shipped else "-"
                print(f"{s:>9} {det.backend:>12} {count_params(det.model):>8} {gflops:>7.3f} {med:>10.2f} {p90:>7.2f} "
                      f"{net:>7.2f} {rest:>11.2f} {100 * rest / med:>9.0f}% {n_det:>5}")
    print("(FLOPs counted by torch.utils.flop_counter, multiply-add = 2 FLOPs, BN folded; pre+post = median total - "
          "median network: letterbox, /255 and CHW, decode, NMS, boxes to the frame; "
          "two one-class models, as the paper ran, would cost about twice the network time: one two-class model is shipped)")


if __name__ == "__main__":
    main()
