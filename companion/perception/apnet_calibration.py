"""Calibrating ActivePerceptionNet at a viewpoint (paper III.A: "a known, calibrated camera pose ... was considered
for this active inference process").

Where the detector's confidence peaks within a blade period depends on the viewpoint (light, perspective, the
detector's quirks), so a network trained on other viewpoints cannot know it. At a calibrated hover the drone
records about two blade periods of crops and confidences, measures the timing (:mod:`rotor_timing`, no simulator
truth), labels every recorded crop with its ``dt1`` and fine-tunes a copy of the network on them. ``dt1`` is
periodic in the picture (a crop just after a peak waits a whole period, one just before waits nothing), so the
loss is on the error wrapped to one blade period and the calibrated network's output is read modulo that period.
"""

from __future__ import annotations

import copy

import numpy as np
import torch

from companion.perception.active_perception_net import ActivePerception, ActivePerceptionNet, to_tensor


def augment_crops(x: torch.Tensor, g: torch.Generator) -> torch.Tensor:
    """Brightness/contrast jitter and a +-1 px shift of a (B, 3, 32, 32) batch in [0, 1] (no flips: a mirrored
    rotor turns the other way)."""
    B = x.shape[0]
    a = 1 + 0.2 * (torch.rand(B, 1, 1, 1, generator=g) - 0.5) * 2
    b = 0.08 * (torch.rand(B, 1, 1, 1, generator=g) - 0.5) * 2
    x = (x * a + b).clamp(0, 1)
    dx, dy = (int(v) for v in torch.randint(-1, 2, (2,), generator=g))
    return torch.roll(x, (dy, dx), (2, 3))


def wrapped_error_s(pred_s: torch.Tensor, target_s: torch.Tensor, period_s: float) -> torch.Tensor:
    """``pred - target`` wrapped to [-period/2, period/2): waiting a whole blade period more is no error."""
    d = pred_s - target_s
    return d - period_s * torch.round(d / period_s)


def calibrate_apnet(net: ActivePerceptionNet, crops: np.ndarray, dt1_s: np.ndarray, period_s: float, steps: int = 400,
                    lr: float = 1e-3, batch: int = 32, seed: int = 0, augment: bool = False) -> ActivePerception:
    """Fine-tune a copy of ``net`` on one viewpoint's crops (N, 32, 32, 3) uint8 labelled ``dt1_s`` (N,) seconds in
    [0, period_s): Adam, Smooth-L1 on the wrapped error. Returns an :class:`ActivePerception` whose predictions
    are taken modulo ``period_s``. ``net`` itself is not changed."""
    if len(crops) != len(dt1_s) or len(crops) < 2:
        raise ValueError(f"{len(crops)} crops and {len(dt1_s)} labels: need two or more of each, as many")
    if not period_s > 0:
        raise ValueError(f"period_s must be positive, got {period_s}")
    tuned = copy.deepcopy(net).train()
    opt = torch.optim.Adam(tuned.parameters(), lr=lr)
    X = to_tensor(crops)
    Y = torch.from_numpy(np.asarray(dt1_s, dtype=np.float32))
    g = torch.Generator().manual_seed(seed)
    for _ in range(steps):
        idx = torch.randint(0, len(X), (min(batch, len(X)),), generator=g)
        xb = augment_crops(X[idx], g) if augment else X[idx]
        err = wrapped_error_s(tuned(xb), Y[idx], period_s)
        loss = torch.nn.functional.smooth_l1_loss(err, torch.zeros_like(err), beta=0.05)
        opt.zero_grad()
        loss.backward()
        opt.step()
    return ActivePerception(tuned.eval(), max_dt_s=period_s, period_s=period_s)
