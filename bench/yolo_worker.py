"""Ultralytics YOLOv8n timing worker for ``bench/detector_speed.py`` (run by it, in the interpreter that has the
``ultralytics`` package; see ``scripts/yolo-venv.sh``). Not part of the project: it imports nothing of ours.

    PYTHON bench/yolo_worker.py --frame FRAME.npy --threads N --imgsz 640 [--imgsz 288x384 ...]

YOLOv8n is built from Ultralytics' own model definition (``YOLO("yolov8n.yaml")``: random weights, 80 classes,
nothing downloaded) and timed through ``predict()`` on the frame (RGB, passed as BGR as Ultralytics expects), as a
user calls it. Protocol, one JSON line each way: ``{"run": K, "imgsz": I}`` -> ``{"ms": [...], "pre": [...],
"inf": [...], "post": [...], "boxes": n}`` (wall ms of each ``predict()`` call and Ultralytics' own split of it);
``{"quit": true}`` ends it. The first line out says what runs: ``{"ready": ..., "note": ...}``.

Where torchvision's C++ operators cannot load (a torchvision wheel built for another torch, as the only one this
machine's registry has for torch 2.13.0+cpu), ``predict()`` cannot even import it; the worker then registers
``torchvision::nms`` with Ultralytics' own pure-torch NMS (``ultralytics.utils.nms.TorchNMS``, the one Ultralytics
uses where torchvision is absent) and says so in the note. With random weights no box passes the 0.25 confidence,
so the NMS is not called on a frame (``boxes`` says how many came out).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
import types

_TORCHVISION_LIB = []  # the torchvision::nms registration, kept alive


def _import_torchvision() -> str:
    """Import torchvision, or make it importable; returns the note for the report."""
    import torch

    try:
        import torchvision  # noqa: F401

        return f"torchvision {torchvision.__version__} with its C++ operators"
    except RuntimeError as exc:
        reason = str(exc).splitlines()[0]
    for k in [k for k in sys.modules if k == "torchvision" or k.startswith("torchvision.")]:
        del sys.modules[k]
    for name in ("torchvision._meta_registrations", "torchvision._autograd_registrations"):
        sys.modules[name] = types.ModuleType(name)  # they register kernels for the operators that did not load
    from ultralytics.utils.nms import TorchNMS

    lib = torch.library.Library("torchvision", "DEF")
    lib.define("nms(Tensor dets, Tensor scores, float iou_threshold) -> Tensor")
    lib.impl("nms", lambda boxes, scores, thres: TorchNMS.nms(boxes, scores, thres), "CPU")
    _TORCHVISION_LIB.append(lib)
    import torchvision
    import torchvision.extension

    torchvision.extension._has_ops = lambda: True
    return (f"torchvision {torchvision.__version__}'s C++ operators do not load with torch {torch.__version__} "
            f"({reason}): torchvision::nms registered with Ultralytics' TorchNMS")


def _imgsz(s: str) -> int | tuple[int, int]:
    """``640`` or ``HxW`` (Ultralytics' order)."""
    if "x" in s:
        h, w = (int(v) for v in s.split("x"))
        return (h, w)
    return int(s)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--frame", required=True, help=".npy of an (H, W, 3) uint8 RGB frame")
    ap.add_argument("--threads", type=int, required=True)
    ap.add_argument("--imgsz", action="append", required=True)
    ap.add_argument("--warmup", type=int, default=10)
    a = ap.parse_args()
    reply = os.fdopen(os.dup(1), "w")  # the protocol's stream; Ultralytics' own prints go to stderr
    os.dup2(2, 1)
    os.environ["OMP_NUM_THREADS"] = str(a.threads)  # Ultralytics sets 1 at import where it is unset
    os.environ.setdefault("YOLO_OFFLINE", "True")
    os.environ.setdefault("YOLO_CONFIG_DIR", tempfile.mkdtemp(prefix="yolo-cfg-"))  # no settings file in $HOME
    import cv2
    import numpy as np
    import torch
    from torch.utils.flop_counter import FlopCounterMode

    torch.set_num_threads(a.threads)
    cv2.setNumThreads(a.threads)  # its letterbox, as ours: the same thread count for everything
    note = _import_torchvision()
    import ultralytics
    from ultralytics import YOLO

    bgr = np.ascontiguousarray(np.load(a.frame)[..., ::-1])
    model = YOLO("yolov8n.yaml")
    sizes = {s: _imgsz(s) for s in a.imgsz}
    model.predict(bgr, imgsz=sizes[a.imgsz[0]], verbose=False)  # sets up the predictor, whose select_device()
    torch.set_num_threads(a.threads)  # sets torch's threads to cpu_count - 1: set ours again
    for sz in sizes.values():
        for _ in range(a.warmup):
            model.predict(bgr, imgsz=sz, verbose=False)
    params = sum(p.numel() for p in model.model.parameters())
    gflops = {}
    for s, sz in sizes.items():  # the network input predict() made of this frame (rect letterbox, stride 32)
        model.predict(bgr, imgsz=sz, verbose=False)
        shape = tuple(model.predictor.preprocess([bgr]).shape)
        with FlopCounterMode(display=False) as fc, torch.inference_mode():
            model.model(torch.zeros(shape))
        gflops[s] = {"input": [shape[3], shape[2]], "gflops": fc.get_total_flops() / 1e9}
    print(json.dumps({"ready": True, "note": note, "ultralytics": ultralytics.__version__, "torch": torch.__version__,
                      "threads": torch.get_num_threads(), "params": params, "sizes": gflops}), file=reply, flush=True)
    for line in sys.stdin:
        cmd = json.loads(line)
        if cmd.get("quit"):
            break
        sz = sizes[cmd["imgsz"]]
        out: dict[str, list[float]] = {"ms": [], "pre": [], "inf": [], "post": []}
        boxes = 0
        for _ in range(int(cmd["run"])):
            t0 = time.perf_counter()
            r = model.predict(bgr, imgsz=sz, verbose=False)[0]
            out["ms"].append((time.perf_counter() - t0) * 1e3)
            out["pre"].append(r.speed["preprocess"])
            out["inf"].append(r.speed["inference"])
            out["post"].append(r.speed["postprocess"])
            boxes += len(r.boxes)
        print(json.dumps({**out, "boxes": boxes, "threads": torch.get_num_threads(), "shape": list(r.orig_shape)}), file=reply, flush=True)


if __name__ == "__main__":
    main()
