"""Labels of a rendered frame: tight 2D boxes from the instance mask, truncation and occlusion flags, the
target's top point in pixels, the blade phase (pure functions; no GL here).

Boxes use the pixel convention of :mod:`sitl.camera.pinhole` (pixel ``i`` covers ``[i-0.5, i+0.5]``):
``box_xyxy_px = (u_min, v_min, u_max, v_max)`` are the outer edges of the extreme mask pixels, and
``box_cxcywh_px = (u, v, w, h)`` the same box as centre and size (the paper's eq. 1).

- ``truncated``: the object's projected geometry reaches outside the image (or behind the camera);
- ``occluded`` (targets only): fewer than ``occlusion_threshold`` of the pixels the target would cover alone
  inside the image are visible (``visible_fraction`` < threshold), i.e. something nearer hides part of it;
- ``top_px``: projection of the truth top point (turbine: upper blade tip at the 'Mercedes' orientation,
  straight above the hub; tower: the peak);
- turbines: ``rotor_angle_rad = phase + omega*t``, ``blade_phase_rad`` = that angle wrapped to [0, 2 pi),
  ``mercedes_phase_rad`` = angle modulo 120 deg (0 = a blade straight up), the current blade tips in pixels.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Callable

import numpy as np

from configs.camera import CameraConfig
from configs.world import ElectricTower, Turbine
from sitl.camera import pinhole
from sitl.world import turbine as T
from sitl.world.scene import Scene


@dataclass
class Label:
    id: int
    name: str
    cls: str
    pixels: int
    box_xyxy_px: tuple[float, float, float, float]
    box_cxcywh_px: tuple[float, float, float, float]
    projected_box_xyxy_px: tuple[float, float, float, float] | None
    truncated: bool
    occluded: bool
    visible_fraction: float
    distance_m: float
    top_ned_m: tuple[float, float, float] | None = None
    top_px: tuple[float, float] | None = None
    top_depth_m: float | None = None
    top_in_image: bool = False
    height_m: float | None = None
    turbine: dict | None = field(default=None)

    def to_dict(self) -> dict:
        return asdict(self)


def mask_box(mask: np.ndarray) -> tuple[int, int, int, int] | None:
    """Inclusive pixel bounds ``(i0, j0, i1, j1)`` of the true pixels of a boolean (H,W) mask, or None."""
    rows = np.flatnonzero(mask.any(axis=1))
    if rows.size == 0:
        return None
    cols = np.flatnonzero(mask[rows[0]:rows[-1] + 1].any(axis=0))
    return int(cols[0]), int(rows[0]), int(cols[-1]), int(rows[-1])


def edges_from_pixels(b: tuple[int, int, int, int]) -> tuple[float, float, float, float]:
    """Inclusive pixel bounds -> box edges in pixel coordinates."""
    i0, j0, i1, j1 = b
    return (i0 - 0.5, j0 - 0.5, i1 + 0.5, j1 + 0.5)


def xyxy_to_cxcywh(b: tuple[float, float, float, float]) -> tuple[float, float, float, float]:
    return (0.5 * (b[0] + b[2]), 0.5 * (b[1] + b[3]), b[2] - b[0], b[3] - b[1])


def turbine_state(t: Turbine, t_s: float, pos, q, cam: CameraConfig) -> dict:
    """Rotor angle, blade phase and the hub and blade tips in pixels at ``t_s``."""
    psi = t.rotor_angle_rad(t_s)
    tips = T.blade_tips_ned_m(t, t_s)
    uv, xc = pinhole.project_ned(np.vstack([t.hub_ned_m, tips]), pos, q, cam)
    top = int(np.argmin(tips[:, 2]))
    return {
        "rotor_angle_rad": psi,
        "blade_phase_rad": psi % (2.0 * math.pi),
        "mercedes_phase_rad": psi % (2.0 * math.pi / 3.0),
        "omega_radps": t.omega_radps,
        "turning": t.omega_radps != 0.0,
        "hub_ned_m": list(t.hub_ned_m),
        "hub_px": _uv(uv[0], xc[0]),
        "blade_tips_ned_m": tips.tolist(),
        "blade_tips_px": [_uv(uv[k + 1], xc[k + 1]) for k in range(3)],
        "upper_tip_index": top,
        "blade_length_m": t.blade_length_m,
        "hub_height_m": t.hub_height_m,
    }


def _uv(p: np.ndarray, xc: float) -> list[float] | None:
    return None if not (xc > 0.0 and np.all(np.isfinite(p))) else [float(p[0]), float(p[1])]


SilhouetteFn = Callable[[np.ndarray, np.ndarray, float, int, tuple[int, int, int, int]], int]


def make_labels(scene: Scene, cam: CameraConfig, pos: np.ndarray, q: np.ndarray, t_s: float,
                instance: np.ndarray, silhouette: SilhouetteFn | None = None,
                occlusion_threshold: float = 0.9, depth_m: np.ndarray | None = None) -> list[Label]:
    """Labels for every instance visible in ``instance`` (H,W int32).

    ``silhouette(pos, q, t, id, region)`` counts the pixels a target covers when drawn alone inside ``region``
    (i0, j0, i1, j1 inclusive); it is called for targets only, and only where another instance's pixels lie
    inside the target's projected box (nearer than the target's farthest vertex, if ``depth_m`` is given).
    Without it, or for distractors, ``occluded`` is False and ``visible_fraction`` 1.
    """
    W, H = cam.width, cam.height
    counts = np.bincount(instance.ravel(), minlength=len(scene.instances) + 1)
    # conductors hide a few pixels at most and touch every tower they hang from: never a reason to re-render
    occluder = np.array([False] + [i.cls != "conductor" for i in scene.instances])
    out: list[Label] = []
    for inst_id in np.flatnonzero(counts[1:]) + 1:
        inst = scene.by_id(int(inst_id))
        verts = inst.vertices_ned_m(t_s)
        uv, xc = pinhole.project_ned(verts, pos, q, cam)
        front = xc > cam.near_m
        behind = not bool(np.all(front))
        pbox = None
        if np.any(front):
            p = uv[front]
            pbox = (float(p[:, 0].min()), float(p[:, 1].min()), float(p[:, 0].max()), float(p[:, 1].max()))
        if pbox is None or behind:
            region = (0, 0, W - 1, H - 1)
        else:
            region = (max(0, int(math.floor(pbox[0] + 0.5))), max(0, int(math.floor(pbox[1] + 0.5))),
                      min(W - 1, int(math.ceil(pbox[2] - 0.5))), min(H - 1, int(math.ceil(pbox[3] - 0.5))))
            if region[0] > region[2] or region[1] > region[3]:
                region = (0, 0, W - 1, H - 1)
        i0, j0, i1, j1 = region
        sub = instance[j0:j1 + 1, i0:i1 + 1]
        m = sub == inst_id
        bpx = mask_box(m)
        if bpx is None or np.count_nonzero(m) != counts[inst_id]:  # pixels outside the projection: use all
            i0, j0, i1, j1 = region = (0, 0, W - 1, H - 1)
            sub = instance
            m = sub == inst_id
            bpx = mask_box(m)
            if bpx is None:
                continue
        bpx = (bpx[0] + i0, bpx[1] + j0, bpx[2] + i0, bpx[3] + j0)
        box = edges_from_pixels(bpx)
        truncated = behind or pbox is None or (pbox[0] < -0.5 or pbox[1] < -0.5 or pbox[2] > W - 0.5
                                               or pbox[3] > H - 0.5)
        visible_fraction = 1.0
        if silhouette is not None and inst.is_target:
            others = occluder[sub] & ~m
            if depth_m is not None and np.any(others):
                others &= depth_m[j0:j1 + 1, i0:i1 + 1] < float(np.max(xc))
            if np.any(others):
                alone = silhouette(pos, q, t_s, int(inst_id), region)
                visible_fraction = min(1.0, float(counts[inst_id]) / max(alone, 1))
        src = inst.source
        lab = Label(int(inst_id), inst.name, inst.cls, int(counts[inst_id]), box, xyxy_to_cxcywh(box), pbox,
                    bool(truncated), bool(visible_fraction < occlusion_threshold), visible_fraction, 0.0)
        if isinstance(src, (Turbine, ElectricTower)):
            top = np.array(src.top_ned_m)
            tuv, txc = pinhole.project_ned(top, pos, q, cam)
            lab.top_ned_m = tuple(float(c) for c in top)
            lab.top_px = None if not txc[0] > 0 else (float(tuv[0, 0]), float(tuv[0, 1]))
            lab.top_depth_m = float(txc[0])
            lab.top_in_image = bool(lab.top_px is not None and -0.5 <= tuv[0, 0] <= W - 0.5
                                    and -0.5 <= tuv[0, 1] <= H - 0.5)
            lab.height_m = float(src.height_m)
            ref = np.array(src.base_ned_m)
        else:
            ref = np.array(getattr(src, "position_ned_m", inst.static.pos.mean(axis=0)), float)
        lab.distance_m = float(np.linalg.norm(ref - pos))
        if isinstance(src, Turbine):
            lab.turbine = turbine_state(src, t_s, pos, q, cam)
        out.append(lab)
    return out
