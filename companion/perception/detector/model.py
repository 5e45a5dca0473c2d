"""A small YOLO-style, anchor-free, one-stage detector (paper section III.B, eq. 1) sized for two CPU cores.

Architecture (YOLOv8's shape, scaled down): Conv-BN-SiLU stem, CSP ("C2f") backbone to strides 8/16/32, SPPF,
a PAN neck (top-down then bottom-up), and a decoupled head per scale: one branch for the class logits and one for
the box as a distribution (DFL) over ``reg_max`` bins of the four distances left/top/right/bottom, in units of the
stride. Input: RGB float in [0, 1], shape (B, 3, H, W), H and W multiples of 32 (letterboxed by :mod:`infer`).
Output of :meth:`YoloDetector.forward`: the raw per-anchor tensor (B, A, 4*reg_max + nc), A = sum of the grid
sizes; :func:`decode` turns it into boxes (x1, y1, x2, y2) in input pixels and class probabilities.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import torch
from torch import nn


@dataclass(frozen=True)
class ModelSpec:
    """What defines the architecture; saved with the weights so that a mismatch is caught on load."""

    nc: int = 2
    reg_max: int = 8
    widths: tuple[int, ...] = (16, 24, 48, 64, 96)
    depths: tuple[int, ...] = (1, 1, 1, 1)
    neck_width: int = 32
    head_width: int = 32
    strides: tuple[int, ...] = field(default=(8, 16, 32))

    def to_dict(self) -> dict:
        d = asdict(self)
        return {k: list(v) if isinstance(v, tuple) else v for k, v in d.items()}

    @classmethod
    def from_dict(cls, d: dict) -> "ModelSpec":
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in d.items()})


class ConvBnAct(nn.Module):
    """Conv2d (no bias) + BatchNorm + SiLU."""

    def __init__(self, c_in: int, c_out: int, k: int = 3, s: int = 1) -> None:
        super().__init__()
        self.conv = nn.Conv2d(c_in, c_out, k, s, k // 2, bias=False)
        self.bn = nn.BatchNorm2d(c_out, eps=1e-3, momentum=0.03)
        self.act = nn.SiLU(inplace=True)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.act(self.bn(self.conv(x)))


class Bottleneck(nn.Module):
    """Two 3x3 convs with an optional residual."""

    def __init__(self, c: int, shortcut: bool = True) -> None:
        super().__init__()
        self.cv1 = ConvBnAct(c, c, 3)
        self.cv2 = ConvBnAct(c, c, 3)
        self.add = shortcut

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = self.cv2(self.cv1(x))
        return x + y if self.add else y


class C2f(nn.Module):
    """CSP block as YOLOv8's C2f: split, n bottlenecks on one half, concatenate every stage, 1x1 fuse."""

    def __init__(self, c_in: int, c_out: int, n: int = 1, shortcut: bool = True) -> None:
        super().__init__()
        self.c = c_out // 2
        self.cv1 = ConvBnAct(c_in, 2 * self.c, 1)
        self.cv2 = ConvBnAct((2 + n) * self.c, c_out, 1)
        self.m = nn.ModuleList(Bottleneck(self.c, shortcut) for _ in range(n))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = list(self.cv1(x).chunk(2, 1))
        for m in self.m:
            y.append(m(y[-1]))
        return self.cv2(torch.cat(y, 1))


class SPPF(nn.Module):
    """Spatial pyramid pooling, fast: three chained 5x5 max-pools concatenated."""

    def __init__(self, c_in: int, c_out: int) -> None:
        super().__init__()
        c_ = c_in // 2
        self.cv1 = ConvBnAct(c_in, c_, 1)
        self.cv2 = ConvBnAct(4 * c_, c_out, 1)
        self.pool = nn.MaxPool2d(5, 1, 2)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = self.cv1(x)
        y1 = self.pool(x)
        y2 = self.pool(y1)
        return self.cv2(torch.cat((x, y1, y2, self.pool(y2)), 1))


class YoloDetector(nn.Module):
    """Backbone + PAN neck + decoupled DFL head. ``forward(x) -> (B, A, 4*reg_max + nc)`` raw outputs."""

    def __init__(self, spec: ModelSpec = ModelSpec()) -> None:
        super().__init__()
        self.spec = spec
        w, d = spec.widths, spec.depths
        self.stem = ConvBnAct(3, w[0], 3, 2)  # /2
        self.stage2 = nn.Sequential(ConvBnAct(w[0], w[1], 3, 2), C2f(w[1], w[1], d[0]))  # /4
        self.stage3 = nn.Sequential(ConvBnAct(w[1], w[2], 3, 2), C2f(w[2], w[2], d[1]))  # /8
        self.stage4 = nn.Sequential(ConvBnAct(w[2], w[3], 3, 2), C2f(w[3], w[3], d[2]))  # /16
        self.stage5 = nn.Sequential(ConvBnAct(w[3], w[4], 3, 2), C2f(w[4], w[4], d[3]), SPPF(w[4], w[4]))  # /32
        n = spec.neck_width
        self.up = nn.Upsample(scale_factor=2, mode="nearest")
        self.td4 = C2f(w[4] + w[3], n, 1, shortcut=False)
        self.td3 = C2f(n + w[2], n, 1, shortcut=False)
        self.down3 = ConvBnAct(n, n, 3, 2)
        self.bu4 = C2f(2 * n, n, 1, shortcut=False)
        self.down4 = ConvBnAct(n, n, 3, 2)
        self.bu5 = C2f(n + w[4], n, 1, shortcut=False)
        h = spec.head_width
        self.box_head = nn.ModuleList(
            nn.Sequential(ConvBnAct(n, h, 3), ConvBnAct(h, h, 3), nn.Conv2d(h, 4 * spec.reg_max, 1))
            for _ in spec.strides
        )
        self.cls_head = nn.ModuleList(
            nn.Sequential(ConvBnAct(n, h, 3), ConvBnAct(h, h, 3), nn.Conv2d(h, spec.nc, 1)) for _ in spec.strides
        )
        self._init_bias()

    def _init_bias(self) -> None:
        """YOLO's prior: boxes ~1 bin, class prob ~ 0.01 so that early BCE is not swamped by background."""
        for box, cls, s in zip(self.box_head, self.cls_head, self.spec.strides):
            nn.init.constant_(box[-1].bias, 1.0)
            nn.init.constant_(cls[-1].bias, -4.6)

    def features(self, x: torch.Tensor) -> list[torch.Tensor]:
        x = self.stem(x)
        x = self.stage2(x)
        p3 = self.stage3(x)
        p4 = self.stage4(p3)
        p5 = self.stage5(p4)
        t4 = self.td4(torch.cat((self.up(p5), p4), 1))
        t3 = self.td3(torch.cat((self.up(t4), p3), 1))
        b4 = self.bu4(torch.cat((self.down3(t3), t4), 1))
        b5 = self.bu5(torch.cat((self.down4(b4), p5), 1))
        return [t3, b4, b5]

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        outs = []
        for f, box, cls in zip(self.features(x), self.box_head, self.cls_head):
            o = torch.cat((box(f), cls(f)), 1)  # (B, 4R+nc, h, w)
            outs.append(o.flatten(2))
        return torch.cat(outs, 2).permute(0, 2, 1).contiguous()


def make_anchors(h: int, w: int, strides: tuple[int, ...], device: torch.device | None = None) -> tuple[torch.Tensor, torch.Tensor]:
    """Anchor points (A, 2) as (x, y) cell centres in input pixels, and the stride of each (A, 1)."""
    pts, st = [], []
    for s in strides:
        gy, gx = torch.meshgrid(
            torch.arange(h // s, device=device, dtype=torch.float32),
            torch.arange(w // s, device=device, dtype=torch.float32),
            indexing="ij",
        )
        pts.append(torch.stack(((gx + 0.5) * s, (gy + 0.5) * s), -1).reshape(-1, 2))
        st.append(torch.full((pts[-1].shape[0], 1), float(s), device=device))
    return torch.cat(pts), torch.cat(st)


def dfl_expect(reg: torch.Tensor, reg_max: int) -> torch.Tensor:
    """Distribution focal loss integral: (..., 4*R) logits -> (..., 4) expected distance in bins (0..R-1)."""
    p = reg.reshape(*reg.shape[:-1], 4, reg_max).softmax(-1)
    bins = torch.arange(reg_max, device=reg.device, dtype=p.dtype)
    return (p * bins).sum(-1)


def dist2bbox(dist_ltrb: torch.Tensor, anchors_xy: torch.Tensor) -> torch.Tensor:
    """Distances (l, t, r, b) from anchor points -> boxes (x1, y1, x2, y2), same units."""
    lt, rb = dist_ltrb[..., :2], dist_ltrb[..., 2:]
    return torch.cat((anchors_xy - lt, anchors_xy + rb), -1)


def decode(
    raw: torch.Tensor, spec: ModelSpec, h: int, w: int, anchors_strides: tuple[torch.Tensor, torch.Tensor] | None = None
) -> tuple[torch.Tensor, torch.Tensor]:
    """Raw (B, A, 4R+nc) -> boxes xyxy in input pixels (B, A, 4) and class probabilities (B, A, nc).
    ``anchors_strides``: the result of :func:`make_anchors` for (h, w), if the caller keeps it."""
    anchors, strides = anchors_strides if anchors_strides is not None else make_anchors(h, w, spec.strides, raw.device)
    R = spec.reg_max
    dist = dfl_expect(raw[..., : 4 * R], R) * strides
    return dist2bbox(dist, anchors), raw[..., 4 * R :].sigmoid()


def count_params(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())
