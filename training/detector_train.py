"""Detector training loop: AdamW, linear warm-up then cosine learning rate, EMA of the weights, checkpoints
(``last.pt`` every epoch, ``best.pt`` by validation mAP@0.5:0.95), resume, seed, CPU or CUDA.
The final EMA weights are exported as ``detector.pt`` in the shipped format (:func:`infer.save_weights`)."""

from __future__ import annotations

import copy
import json
import logging
import math
import random
import sys
import time
from datetime import datetime, timezone
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from companion.perception.detector.infer import Detector, save_weights
from companion.perception.detector.loss import DetectionLoss, LossGains
from companion.perception.detector.model import ModelSpec, YoloDetector, count_params
from training.detector_data import augment, collate, load_split, random_crop


log = logging.getLogger("training")


def _export_onnx(weights: Path) -> None:
    """The ONNX Runtime backend's file beside the new weights (it needs the ``onnx`` package; without it the
    detector runs on torch and says so when loaded)."""
    from companion.perception.detector.export import export_onnx

    try:
        export_onnx(weights)
    except RuntimeError as exc:
        log.warning("no detector.onnx beside %s: %s", weights, exc)


def spec_from_config(cfg, nc: int) -> ModelSpec:
    m = cfg.model
    return ModelSpec(nc=nc, reg_max=m.reg_max, widths=tuple(m.widths), depths=tuple(m.depths), neck_width=m.neck_width, head_width=m.head_width)


def _atomic_save(obj: dict, path: Path) -> None:
    """Write a checkpoint so that an interrupted run never leaves a truncated file (temp file + rename)."""
    tmp = path.with_suffix(path.suffix + ".tmp")
    torch.save(obj, str(tmp))
    tmp.replace(path)


def seed_all(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)


class ModelEMA:
    """Exponential moving average of the weights, decay ramped up as YOLOv5/8 (d * (1 - exp(-n/2000)))."""

    def __init__(self, model: torch.nn.Module, decay: float) -> None:
        self.ema = copy.deepcopy(model).eval()
        for p in self.ema.parameters():
            p.requires_grad_(False)
        self.decay = decay
        self.updates = 0

    @torch.no_grad()
    def update(self, model: torch.nn.Module) -> None:
        self.updates += 1
        d = self.decay * (1 - math.exp(-self.updates / 2000))
        msd = model.state_dict()
        for k, v in self.ema.state_dict().items():
            if v.dtype.is_floating_point:
                v.mul_(d).add_(msd[k].detach(), alpha=1 - d)
            else:
                v.copy_(msd[k])


def evaluate_model(model: YoloDetector, classes: list[str], imgs: np.ndarray, labels, input_wh, conf_op: float, batch: int = 32):
    """Metrics of ``model`` on letterboxed images (boxes in input px); returns (per-class, overall)."""
    from training.metrics import evaluate

    det = Detector(copy.deepcopy(model).cpu(), classes, input_wh, conf_thres=0.001, iou_thres=0.6, max_det=100, min_std=0.0)
    preds = []
    for i in range(0, len(imgs), batch):
        preds.extend(det.predict_raw(list(imgs[i : i + batch])))
    return evaluate(preds, labels, classes, conf_op)


def train_detector(
    data: str | Path,
    out: str | Path,
    cfg,
    epochs: int | None = None,
    batch: int | None = None,
    seed: int = 0,
    device: str = "cpu",
    resume: bool = False,
    threads: int = 2,
    command: str = "",
    log=print,
    init: str | Path | None = None,
) -> dict:
    """Train on ``data`` (YOLO layout, splits train and val); write checkpoints and ``detector.pt`` to ``out``.
    Returns a summary (epochs, losses, validation metrics, wall time)."""
    torch.set_num_threads(threads)
    seed_all(seed)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    tc = cfg.train
    epochs = epochs or tc.epochs
    batch = batch or tc.batch
    in_w, in_h = cfg.inference.input_width, cfg.inference.input_height
    if device == "cuda" and not torch.cuda.is_available():
        raise RuntimeError("--device cuda asked but torch.cuda.is_available() is False")
    dev = torch.device(device)
    t_load = time.time()
    tr_imgs, tr_labels, _, spec_data = load_split(data, "train", in_w, in_h, resize=cfg.inference.resize)
    classes = spec_data.classes
    try:
        va_imgs, va_labels, _, _ = load_split(data, "val", in_w, in_h, len(classes), resize=cfg.inference.resize)
    except ValueError:
        va_imgs, va_labels = None, None
    log(f"loaded {len(tr_imgs)} train / {0 if va_imgs is None else len(va_imgs)} val images in {time.time() - t_load:.1f} s")
    spec = spec_from_config(cfg, len(classes))
    model = YoloDetector(spec).to(dev).to(memory_format=torch.channels_last)
    if init is not None:  # fine-tune from shipped-format weights with a fresh schedule
        from companion.perception.detector.infer import load_weights

        m0, c0, _, _ = load_weights(init)
        if c0 != classes or m0.spec != spec:
            raise ValueError(f"{init}: classes {c0} / architecture differ from this run's {classes}")
        model.load_state_dict(m0.state_dict())
        log(f"initialised from {init}")
    log(f"model: {count_params(model)} parameters, input {in_w}x{in_h}, classes {classes}")
    decay, no_decay = [], []
    for n_, p in model.named_parameters():
        (no_decay if p.ndim <= 1 else decay).append(p)
    opt = torch.optim.AdamW([{"params": decay, "weight_decay": tc.weight_decay}, {"params": no_decay, "weight_decay": 0.0}], lr=tc.lr)
    ema = ModelEMA(model, tc.ema_decay)
    crit = DetectionLoss(spec, LossGains(tc.box_gain, tc.cls_gain, tc.dfl_gain), tc.topk)
    start_epoch, best, history = 0, -1.0, []
    last_p = out / "last.pt"
    if resume:
        if not last_p.is_file():
            raise FileNotFoundError(f"{last_p}: no checkpoint to resume from")
        ck = torch.load(str(last_p), map_location=dev, weights_only=False)
        model.load_state_dict(ck["model"])
        ema.ema.load_state_dict(ck["ema"])
        ema.updates = ck["ema_updates"]
        opt.load_state_dict(ck["opt"])
        start_epoch, best, history = ck["epoch"] + 1, ck["best"], ck["history"]
        seed = ck["seed"]
        log(f"resumed from {last_p} at epoch {start_epoch}")
    n = len(tr_imgs)
    steps_per_epoch = max(1, n // batch)
    total = epochs * steps_per_epoch
    warm = int(tc.warmup_epochs * steps_per_epoch)
    t0 = time.time()
    metrics_last = None
    for epoch in range(start_epoch, epochs):
        rng = np.random.default_rng([seed, epoch])
        perm = rng.permutation(n)
        crop = tc.crop is not None and epoch < epochs - tc.full_size_epochs
        bs = batch if crop or tc.crop is None else max(1, batch // 4)
        steps = steps_per_epoch if crop or tc.crop is None else max(1, n // 4 // bs)  # a quarter of the images: same cost as a window epoch
        cw, ch = (tc.crop if crop else (in_w, in_h))
        model.train()
        run = {"loss": 0.0, "box": 0.0, "cls": 0.0, "dfl": 0.0}
        bar = tqdm(range(steps), desc=f"epoch {epoch + 1}/{epochs} {cw}x{ch}", file=sys.stderr, mininterval=5.0, leave=False)
        for it in bar:
            step = epoch * steps_per_epoch + int(it * steps_per_epoch / steps)
            lr = tc.lr * (step + 1) / max(1, warm) if step < warm else tc.lr * 0.5 * (1 + math.cos(math.pi * (step - warm) / max(1, total - warm)))
            lr = max(lr, tc.lr * 0.01)
            for g in opt.param_groups:
                g["lr"] = lr
            idx = perm[it * bs : (it + 1) * bs]
            samples = [augment(tr_imgs[i], tr_labels[i][0], tr_labels[i][1], rng, tc.augment) for i in idx]
            if crop:
                samples = [random_crop(im, c, b, cw, ch, rng) for im, c, b in samples]
            x, gc, gb, gm = (t.to(dev) for t in collate(samples))
            raw = model(x.contiguous(memory_format=torch.channels_last))
            loss, parts = crit(raw, gc, gb, gm, ch, cw)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), 10.0)
            opt.step()
            ema.update(model)
            run["loss"] += float(loss.detach()) / len(idx)
            for k, v in parts.items():
                run[k] += v
            bar.set_postfix(loss=f"{run['loss'] / (it + 1):.3f}", lr=f"{lr:.2e}")
        bar.close()
        rec = {k: v / steps for k, v in run.items()} | {"epoch": epoch + 1, "wall_s": round(time.time() - t0, 1)}
        do_val = va_imgs is not None and ((epoch + 1) % tc.val_every == 0 or epoch + 1 == epochs)
        if do_val:
            _, ov = evaluate_model(ema.ema, classes, va_imgs, va_labels, (in_w, in_h), cfg.inference.conf_thres)
            rec |= {"val_" + k: round(v, 4) for k, v in ov.items()}
            metrics_last = ov
            if ov["map50_95"] > best:
                best = ov["map50_95"]
                _atomic_save({"ema": ema.ema.state_dict(), "epoch": epoch, "val": ov}, out / "best.pt")
        history.append(rec)
        _atomic_save(
            {"model": model.state_dict(), "ema": ema.ema.state_dict(), "ema_updates": ema.updates, "opt": opt.state_dict(),
             "epoch": epoch, "best": best, "history": history, "seed": seed},
            last_p,
        )
        log(json.dumps(rec))
    final = copy.deepcopy(ema.ema).cpu()
    if (out / "best.pt").is_file():
        final.load_state_dict(torch.load(str(out / "best.pt"), map_location="cpu", weights_only=False)["ema"])
    meta = {
        "command": command,
        "seed": seed,
        "data": str(data),
        "epochs": epochs,
        "batch": batch,
        "train_images": n,
        "val": metrics_last,
        "best_val_map50_95": best,
        "init": str(init) if init else None,
        "resize": cfg.inference.resize,  # the letterbox the weights learnt: Detector.load warns when run with another
        "date_utc": datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "params": count_params(final),
    }
    save_weights(out / "detector.pt", final, classes, (in_w, in_h), meta)
    _export_onnx(out / "detector.pt")
    (out / "history.json").write_text(json.dumps(history, indent=1))
    return {"history": history, "meta": meta, "weights": str(out / "detector.pt")}
