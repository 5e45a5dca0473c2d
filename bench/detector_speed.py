"""Detector speed: parameters, FLOPs, median/p90 ms per 640x480 frame on N CPU threads, pre-processing
(letterbox), decode and NMS included, for the shipped weights (or --weights) and for other input sizes, one row
per inference backend (torch, onnxruntime); and, side by side in the same run, Ultralytics' YOLOv8n
``predict()`` on the same frame where an interpreter with ``ultralytics`` is found.

    .venv/bin/python bench/detector_speed.py [--weights W] [--threads 1 2] [--frames 100]
                                             [--sizes 320x256,384x288,640x480] [--backend torch onnxruntime]
                                             [--yolo-python P | --no-yolo] [--yolo-imgsz 640,288x384]

Frames: a rendered scene of the paper world if the renderer works, else a synthetic frame. The backends of one
input size are timed alternately, frame by frame, in this one process (a load on the machine hits both alike).
Other input sizes use untrained weights of the same architecture (timing only), exported to a temporary ONNX file
for the onnxruntime rows (needs the ``onnx`` package; without it those rows are left out).

YOLOv8n (``bench/yolo_worker.py``): built from Ultralytics' model definition with random weights, run by another
process in the interpreter ``--yolo-python`` (default: ``.venv-yolo/bin/python`` made by
``scripts/yolo-venv.sh``, else this one if it has ``ultralytics``), with the same thread count (torch and OpenCV).
The two processes take turns in blocks of 5 frames, so a load on the machine hits both alike; the ratio of the
medians is printed beside the absolute figures, with the machine's name. Prints tables.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cv2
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
        from training.synthetic import draw_scene

        return draw_scene(np.random.default_rng(0))[0], f"synthetic ({type(exc).__name__})"


def time_detect(dets: list, img: np.ndarray, n: int, between=None, block: int = 5) -> list[tuple[float, float, float, float]]:
    """Per detector: median and p90 total ms, and median ms of the network alone and of the rest (letterbox,
    /255 and CHW, decode, NMS, box mapping). The detectors are timed alternately, frame by frame; after every
    ``block`` frames ``between(block)`` runs (the other process's turn)."""
    for det in dets:
        for _ in range(10):
            det.detect(img)
    xs = []
    for det in dets:
        lb, _ = letterbox(img, *det.input_wh)
        xs.append(np.ascontiguousarray(lb.transpose(2, 0, 1)[None], dtype=np.float32) / np.float32(255.0))
    tot: list[list[float]] = [[] for _ in dets]
    net: list[list[float]] = [[] for _ in dets]
    for i in range(n):
        if between is not None and i and i % block == 0:
            between(block)
        for k, det in enumerate(dets):
            t0 = time.perf_counter()
            det.detect(img)
            t1 = time.perf_counter()
            det.network(xs[k])
            t2 = time.perf_counter()
            tot[k].append((t1 - t0) * 1e3)
            net[k].append((t2 - t1) * 1e3)
    if between is not None:
        between(block)
    out = []
    for t, m in zip(tot, net):
        t, m = np.array(t), np.array(m)
        out.append((float(np.median(t)), float(np.percentile(t, 90)), float(np.median(m)), float(np.median(t) - np.median(m))))
    return out


STAGES = ("check", "pre", "network", "post")


def time_stages(det, img: np.ndarray, n: int, between=None, block: int = 5) -> dict[str, float]:
    """Median ms of each step of one ``detect`` call, timed inside the call's own sequence (the steps
    ``Detector.detect`` runs: ``usable``, ``prepare``, ``network``, ``finish``), so each step pays the cold caches
    and the thread wake-ups it meets in use; ``total`` is the median of their sums. ``between`` as in
    :func:`time_detect`."""
    ts: dict[str, list[float]] = {k: [] for k in (*STAGES, "total")}
    shape = [img.shape[:2]]
    for i in range(10 + n):
        if between is not None and i > 10 and (i - 10) % block == 0:
            between(block)
        with torch.inference_mode():
            t0 = time.perf_counter()
            det.usable(img)
            t1 = time.perf_counter()
            x, maps = det.prepare([img])
            t2 = time.perf_counter()
            raw = det.network(x)
            t3 = time.perf_counter()
            det.finish(raw, maps, shape)
            t4 = time.perf_counter()
        if i >= 10:
            for k, a, b in zip((*STAGES, "total"), (t0, t1, t2, t3, t0), (t1, t2, t3, t4, t4)):
                ts[k].append((b - a) * 1e3)
    if between is not None:
        between(block)
    return {k: float(np.median(v)) for k, v in ts.items()}


def detectors(weights: str | None, wh: tuple[int, int], backends: list[str], base, tmp: Path, **kw) -> list:
    """One detector per backend at input size ``wh`` (the shipped weights at their size, else untrained ones);
    ``kw``: overrides of the detector config (``resize``)."""
    from companion.perception.detector.infer import Detector, save_weights
    from companion.perception.detector.model import YoloDetector

    if wh == tuple(base.input_wh):
        return [Detector.load(weights, backend=b, **kw) for b in backends]
    pt = tmp / f"untrained_{wh[0]}x{wh[1]}.pt"
    save_weights(pt, YoloDetector(base.spec), base.classes, wh,
                 {"note": "untrained, timing only", "resize": kw.get("resize", base.resize)})
    out = []
    for b in backends:
        if b == "onnxruntime":
            try:
                from companion.perception.detector.export import export_onnx

                export_onnx(pt)
            except RuntimeError as exc:
                print(f"  {wh[0]}x{wh[1]} onnxruntime left out: {exc}")
                continue
        out.append(Detector.load(pt, backend=b, **kw))
    return out


class YoloWorker:
    """``bench/yolo_worker.py`` in another interpreter: YOLOv8n ``predict()`` timed there, on request."""

    def __init__(self, python: str, frame_npy: Path, threads: int, sizes: list[str]) -> None:
        cmd = [python, str(Path(__file__).with_name("yolo_worker.py")), "--frame", str(frame_npy), "--threads",
               str(threads)] + [a for sz in sizes for a in ("--imgsz", sz)]
        self.proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                                     text=True)
        self.info = self._read()
        self.sizes, self.threads = sizes, threads
        self.times: dict[str, dict[str, list[float]]] = {sz: {"ms": [], "pre": [], "inf": [], "post": []} for sz in sizes}
        self.boxes = 0

    def _read(self) -> dict:
        line = self.proc.stdout.readline()
        if not line:
            raise RuntimeError(f"yolo worker ended (exit {self.proc.wait()})")
        return json.loads(line)

    def run(self, k: int) -> None:
        """``k`` predict() calls at each input size, appended to ``times``."""
        for sz in self.sizes:
            self.proc.stdin.write(json.dumps({"run": k, "imgsz": sz}) + "\n")
            self.proc.stdin.flush()
            r = self._read()
            if r["threads"] != self.threads:
                raise RuntimeError(f"yolo worker runs {r['threads']} torch threads, not {self.threads}")
            for key in ("ms", "pre", "inf", "post"):
                self.times[sz][key].extend(r[key])
            self.boxes += r["boxes"]

    def close(self) -> None:
        try:
            self.proc.stdin.write(json.dumps({"quit": True}) + "\n")
            self.proc.stdin.close()
            self.proc.wait(10)
        except (OSError, subprocess.TimeoutExpired):
            self.proc.kill()


def find_yolo_python(arg: str | None) -> str | None:
    """The interpreter that has ``ultralytics``: ``arg``, else ``.venv-yolo``, else this one; None if none has."""
    cands = [arg] if arg else [str(Path(__file__).resolve().parents[1] / ".venv-yolo" / "bin" / "python"), sys.executable]
    for c in cands:
        if c and Path(c).exists() and subprocess.run([c, "-c", "import ultralytics"], capture_output=True).returncode == 0:
            return c
    return None


def machine() -> str:
    """Host name, CPU model and core count, for the table's heading."""
    model = platform.processor() or "?"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{platform.node()}: {model}, {os.cpu_count()} logical cores, load average {os.getloadavg()[0]:.1f}"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--weights", default=None)
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--frames", type=int, default=100)
    ap.add_argument("--sizes", default="320x256,384x288,640x480")
    ap.add_argument("--backend", nargs="+", default=["torch", "onnxruntime"], choices=["torch", "onnxruntime"])
    ap.add_argument("--yolo-python", default=None, help="interpreter with ultralytics (default: .venv-yolo, this one)")
    ap.add_argument("--no-yolo", action="store_true")
    ap.add_argument("--resize", choices=["area", "linear"], default=None,
                    help="letterbox interpolation (default: the detector config's inference.resize)")
    ap.add_argument("--yolo-imgsz", default="640,288x384", help="predict() imgsz values: 640 (its default), HxW")
    a = ap.parse_args()
    from companion.perception.detector.infer import Detector
    from companion.perception.detector.model import count_params

    img, src = frame()
    yolo_py = None if a.no_yolo else find_yolo_python(a.yolo_python)
    print(f"machine {machine()}")
    from configs.detector import load_detector_config

    resize = a.resize or load_detector_config().inference.resize
    print(f"frame: 640x480 ({src}); torch {torch.__version__}; weights: {a.weights or 'shipped'}; letterbox resize "
          f"{resize}; YOLOv8n: "
          + (yolo_py or "no interpreter with ultralytics (bash scripts/yolo-venv.sh makes .venv-yolo)"))
    with tempfile.TemporaryDirectory() as tmp:
        np.save(Path(tmp) / "frame.npy", img)
        for threads in a.threads:
            torch.set_num_threads(threads)
            cv2.setNumThreads(threads)
            base = Detector.load(a.weights, backend="torch", resize=resize)
            yolo = YoloWorker(yolo_py, Path(tmp) / "frame.npy", threads, a.yolo_imgsz.split(",")) if yolo_py else None
            print(f"\n{threads} thread{'s' if threads > 1 else ''} (torch, ONNX Runtime intra-op, OpenCV)")
            print(f"{'input':>9} {'backend':>12} {'params':>8} {'GFLOPs':>7} {'median ms':>10} {'p90 ms':>7} {'net ms':>7} "
                  f"{'pre+post ms':>11} {'pre+post %':>10} {'dets':>5}")
            shipped_rows, stage_rows = [], []
            try:
                for s in a.sizes.split(","):
                    w, h = (int(v) for v in s.split("x"))
                    dets = detectors(a.weights, (w, h), a.backend, base, Path(tmp),
                                     resize=resize)
                    if not dets:
                        continue
                    with FlopCounterMode(display=False) as fc, torch.inference_mode():
                        dets[0].model(torch.rand(1, 3, h, w))
                    gflops = fc.get_total_flops() / 1e9
                    shipped = (w, h) == tuple(base.input_wh)
                    between = yolo.run if (yolo is not None and shipped) else None
                    for det, (med, p90, net, rest) in zip(dets, time_detect(dets, img, a.frames, between)):
                        n_det = str(len(det.detect(img))) if shipped else "-"
                        print(f"{s:>9} {det.backend:>12} {count_params(det.model):>8} {gflops:>7.3f} {med:>10.2f} {p90:>7.2f} "
                              f"{net:>7.2f} {rest:>11.2f} {100 * rest / med:>9.0f}% {n_det:>5}")
                        if shipped:
                            shipped_rows.append((det.backend, med))
                            stage_rows.append((det.backend, time_stages(det, img, a.frames, between)))
                for backend, st in stage_rows:
                    pp = st["check"] + st["pre"] + st["post"]
                    print(f"  inside the call, {backend} at {base.input_wh[0]}x{base.input_wh[1]}: "
                          + ", ".join(f"{k} {st[k]:.2f}" for k in STAGES)
                          + f" ms; total {st['total']:.2f} ms, check + letterbox + decode + NMS {pp:.2f} ms = "
                          f"{100 * pp / st['total']:.0f} %")
                if yolo is not None:
                    for sz in yolo.sizes:
                        t = {k: np.array(v) for k, v in yolo.times[sz].items()}
                        med = float(np.median(t["ms"]))
                        net = float(np.median(t["inf"]))
                        info = yolo.info["sizes"][sz]
                        label = f"{info['input'][0]}x{info['input'][1]}"
                        print(f"{label:>9} {'YOLOv8n':>12} {yolo.info['params']:>8} {info['gflops']:>7.3f} {med:>10.2f} "
                              f"{float(np.percentile(t['ms'], 90)):>7.2f} {net:>7.2f} {med - net:>11.2f} "
                              f"{100 * (med - net) / med:>9.0f}% {'-':>5}   predict(imgsz={sz})")
                    for sz in yolo.sizes:
                        ym = float(np.median(yolo.times[sz]["ms"]))
                        print(f"  YOLOv8n predict(imgsz={sz}) / ours: "
                              + ", ".join(f"{b} {ym / m:.1f}x" for b, m in shipped_rows))
            finally:
                if yolo is not None:
                    yolo.close()
        if yolo is not None:
            print(f"\nYOLOv8n: ultralytics {yolo.info['ultralytics']}, torch {yolo.info['torch']}, random weights "
                  f"(80 classes), {yolo.boxes} boxes out in all; its net ms is predict()'s own 'inference' figure; "
                  f"{yolo.info['note']}")
    print("(FLOPs counted by torch.utils.flop_counter, multiply-add = 2 FLOPs, BN folded; pre+post = median total - "
          "median network alone (run again on a warm input, so it also holds what the network pays only in the call: "
          "cold caches, a second thread's wake-up); 'inside the call': each step timed in the call's own sequence; "
          "two one-class models, as the paper ran, would cost about twice the network time: one two-class model is shipped)")


if __name__ == "__main__":
    main()
