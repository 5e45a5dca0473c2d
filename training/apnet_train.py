"""ActivePerceptionNet training and evaluation on ``apnet.npz`` (see :mod:`apnet_data`): Adam, Smooth-L1 loss on
seconds, augmentations (brightness/contrast jitter, +-1 px shifts; no flips: a mirrored rotor turns the other
way), best epoch by validation MAE."""

from __future__ import annotations

import json
import time
from datetime import datetime, timezone
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from companion.perception.active_perception_net import ActivePerception, ActivePerceptionNet, save_apnet, to_tensor
from companion.perception.apnet_calibration import augment_crops


def load_apnet_split(data: str | Path, split: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    p = Path(data) / "apnet.npz"
    if not p.is_file():
        raise FileNotFoundError(f"{p}: missing (make it with 'python -m training dataset apnet')")
    z = np.load(p)
    m = z["split"] == split
    if not m.any():
        raise ValueError(f"{p}: no frames in split {split!r}")
    return z["crops"][m], z["dt_s"][m].astype(np.float32), z["view"][m]


def mae_of(net: ActivePerceptionNet, crops: np.ndarray, dt: np.ndarray, max_dt: float) -> float:
    pred = ActivePerception(net, max_dt).predict_crops(crops)
    return float(np.mean(np.abs(pred - dt)))


def train_apnet(data: str | Path, out: str | Path, cfg, epochs: int | None = None, batch: int | None = None, seed: int = 0,
                device: str = "cpu", threads: int = 2, command: str = "") -> dict:
    torch.set_num_threads(threads)
    torch.manual_seed(seed)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    ac = cfg.apnet
    epochs = epochs or ac.epochs
    batch = batch or ac.batch
    xtr, ytr, _ = load_apnet_split(data, "train")
    xva, yva, _ = load_apnet_split(data, "val")
    max_dt = float(np.max(ytr)) * 1.05
    dev = torch.device(device)
    net = ActivePerceptionNet().to(dev)
    opt = torch.optim.Adam(net.parameters(), lr=ac.lr)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, epochs)
    X, Y = to_tensor(xtr), torch.from_numpy(ytr)
    g = torch.Generator().manual_seed(seed)
    best, best_state, hist = float("inf"), None, []
    baseline = float(np.mean(np.abs(yva - np.mean(ytr))))  # predicting the mean: what "learned nothing" scores
    t0 = time.time()
    for ep in tqdm(range(epochs), desc="apnet", mininterval=5.0):
        net.train()
        perm = torch.randperm(len(X), generator=g)
        tot = 0.0
        for i in range(0, len(X), batch):
            idx = perm[i : i + batch]
            x = augment_crops(X[idx], g).to(dev)
            loss = torch.nn.functional.smooth_l1_loss(net(x), Y[idx].to(dev), beta=0.1)
            opt.zero_grad()
            loss.backward()
            opt.step()
            tot += float(loss.detach()) * len(idx)
        sched.step()
        net.eval()
        va = mae_of(net.cpu(), xva, yva, max_dt)
        net.to(dev)
        hist.append({"epoch": ep + 1, "loss": tot / len(X), "val_mae_s": va})
        if va < best:
            best = va
            best_state = {k: v.detach().cpu().clone() for k, v in net.state_dict().items()}
    net = ActivePerceptionNet()
    net.load_state_dict(best_state)
    meta = {"command": command, "seed": seed, "data": str(data), "epochs": epochs, "train_frames": int(len(X)),
            "val_mae_s": best, "val_mae_predict_mean_s": baseline, "max_dt_s": max_dt,
            "date_utc": datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"), "wall_s": round(time.time() - t0, 1)}
    save_apnet(out / "apnet.pt", net, meta)
    (out / "history.json").write_text(json.dumps(hist, indent=1))
    return meta


def eval_apnet(data: str | Path, weights: str | Path | None = None, split: str = "test") -> dict:
    """MAE (s) of dt1 on a split, against the mean-predictor baseline, and per-viewpoint MAE spread."""
    ap = ActivePerception.load(weights)
    x, y, view = load_apnet_split(data, split)
    pred = ap.predict_crops(x)
    err = np.abs(pred - y)
    xtr, ytr, _ = load_apnet_split(data, "train")
    per_view = [float(err[view == v].mean()) for v in np.unique(view)]
    return {"split": split, "frames": int(len(y)), "views": int(len(per_view)), "mae_s": float(err.mean()),
            "median_abs_err_s": float(np.median(err)), "mae_predict_train_mean_s": float(np.mean(np.abs(y - ytr.mean()))),
            "per_view_mae_s_min": min(per_view), "per_view_mae_s_max": max(per_view), "dt_s_mean": float(y.mean())}
