"""A still rotor in one frame: the hub and the blade length from the blades' straight lines.

A turning rotor gives its hub and blade length by the blade fit (eq. 8, motion masks); a still one shows no motion,
so they come from a single image instead. The blades are thin straight strips that meet at the hub:

- object pixels: in each row of the window around the detection, those that differ from the row's median (the
  sky behind the turbine changes with the row, not across it) by at least ``min_contrast`` grey levels; rows at or
  below ``sky_end_v`` (the horizon, from the attitude) are left out: the ground behind them is textured;
- lines, one after another by RANSAC (a fixed seed: the same frame gives the same answer), each refined by total
  least squares on its inliers; the strip a line explains (its own thickness, measured across it) is taken away
  before the next;
- the lines within ``vertical_deg`` of vertical that reach below the others' meeting point are the tower (and a
  blade pointing down hides in front of it); the other lines are blades, and the hub is their least-squares
  intersection; each blade's tip is the end of its inliers away from the hub, half a pixel beyond the last one;
- the blade length: the rotor plane is vertical, so a blade's rise above the hub (``v_hub - v_tip``) is
  ``l cos(beta_k)`` whatever the angle the rotor is seen from, with ``beta_k = beta + k 120 deg``: two or three tips
  give ``l`` and ``beta`` by linear least squares (a blade hidden in front of the tower, or cut by the horizon,
  left out); the columns, foreshortened by the angle the disc is seen at, tell the sense of the blades' order.

The tip at the 'Mercedes' orientation then lies ``l`` straight above the hub: ``(u_hub, v_hub - l)``, the point whose
height the turbine measurement reports. Meant for the approach-stop range, where a blade spans tens of pixels and
is a few pixels wide; pixels are (u right, v down), the image's own.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class StillRotor:
    """The rotor measured in one frame (px): ``hub_uv``, each blade's tip found (``tips_uv``, 2 or 3 of them),
    the blade length ``blade_px`` and the tip at 'Mercedes' ``mercedes_tip_uv`` = hub + ``blade_px`` up."""

    hub_uv: tuple[float, float]
    tips_uv: tuple[tuple[float, float], ...]
    blade_px: float
    beta0_rad: float  # the angle of the first tip's blade (rad, from up, clockwise on the image as eq. 8)
    hub_rms_px: float  # the blade lines' distances from the hub (rms): how well they meet

    @property
    def mercedes_tip_uv(self) -> tuple[float, float]:
        return (self.hub_uv[0], self.hub_uv[1] - self.blade_px)

    @property
    def upper_tip_uv(self) -> tuple[float, float]:
        """The highest tip (px)."""
        return min(self.tips_uv, key=lambda uv: uv[1])

    @property
    def upper_drop_px(self) -> float:
        """How far the highest tip lies below the 'Mercedes' tip: ``l (1 - cos beta_up)`` (px, >= 0)."""
        return max(0.0, self.upper_tip_uv[1] - self.mercedes_tip_uv[1])


@dataclass(frozen=True)
class _Line:
    centre: np.ndarray  # a point on the line (the inliers' mean)
    d: np.ndarray  # unit direction
    pts: np.ndarray  # its inliers (N, 2)
    strip: np.ndarray  # every point of the strip it explains (N, 2): the blade's whole width


def object_mask(gray: np.ndarray, box_xyxy: tuple[float, float, float, float], min_contrast: float = 3.0,
                sky_end_v: float | None = None, pad_px: int = 4, noise_k: float = 5.0) -> tuple[np.ndarray, int, int]:
    """The object pixels in the box grown by ``pad_px`` (module docstring); returns (mask, u0, v0), the mask's
    top-left pixel in the image. The row's background is its median over the window widened by half the box's
    width on each side (the turbine covers a small part of that)."""
    g = np.asarray(gray)
    if g.ndim != 2:
        raise ValueError(f"expected a grey image, got shape {g.shape}")
    h, w = g.shape
    u0, v0 = max(0, int(math.floor(box_xyxy[0])) - pad_px), max(0, int(math.floor(box_xyxy[1])) - pad_px)
    u1, v1 = min(w, int(math.ceil(box_xyxy[2])) + pad_px + 1), min(h, int(math.ceil(box_xyxy[3])) + pad_px + 1)
    if sky_end_v is not None:
        v1 = min(v1, int(math.floor(sky_end_v)))
    if u1 - u0 < 3 or v1 - v0 < 3:
        return np.zeros((0, 0), bool), u0, v0
    half = max(10, (u1 - u0) // 2)
    wide = g[v0:v1, max(0, u0 - half):min(w, u1 + half)].astype(np.float32)
    bg = np.median(wide, axis=1, keepdims=True)
    # a textured background (the ground) raises its row's threshold: noise_k robust deviations of the row
    mad = 1.4826 * np.median(np.abs(wide - bg), axis=1, keepdims=True)
    return np.abs(g[v0:v1, u0:u1].astype(np.float32) - bg) >= np.maximum(min_contrast, noise_k * mad), u0, v0


def _tls(pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Total least squares line through ``pts``: (centre, unit direction)."""
    c = pts.mean(axis=0)
    _, _, vt = np.linalg.svd(pts - c, full_matrices=False)
    return c, vt[0]


def _perp(pts: np.ndarray, c: np.ndarray, d: np.ndarray) -> np.ndarray:
    return (pts[:, 0] - c[0]) * d[1] - (pts[:, 1] - c[1]) * d[0]


def fit_lines(pts: np.ndarray, max_lines: int = 6, inlier_px: float = 1.5, min_inliers: int = 12,
              min_span_px: float = 10.0, iterations: int = 300, seed: int = 0) -> list[_Line]:
    """Sequential RANSAC lines through the points (module docstring); each line's strip (its measured thickness
    plus ``inlier_px``) is removed before the next."""
    rng = np.random.default_rng(seed)
    rest = np.asarray(pts, dtype=float)
    lines: list[_Line] = []
    while len(lines) < max_lines and len(rest) >= min_inliers:
        n = len(rest)
        i, j = rng.integers(0, n, iterations), rng.integers(0, n, iterations)
        a, b = rest[i], rest[j]
        d = b - a
        norm = np.hypot(d[:, 0], d[:, 1])
        ok = norm >= 3.0
        if not ok.any():
            break
        a, d = a[ok], d[ok] / norm[ok, None]
        # distances of every point from every candidate line: (iterations, n)
        dist = np.abs((rest[None, :, 0] - a[:, None, 0]) * d[:, None, 1] - (rest[None, :, 1] - a[:, None, 1]) * d[:, None, 0])
        k = int(np.argmax((dist <= inlier_px).sum(axis=1)))
        inl = dist[k] <= inlier_px
        c, u = a[k], d[k]
        for _ in range(2):  # refine on the inliers, then take the inliers afresh
            if inl.sum() < 2:
                break
            c, u = _tls(rest[inl])
            inl = np.abs(_perp(rest, c, u)) <= inlier_px
        t = (rest[:, 0] - c[0]) * u[0] + (rest[:, 1] - c[1]) * u[1]
        if inl.sum() < min_inliers or float(np.ptp(t[inl])) < min_span_px:
            break
        # the strip: the points beside the line within its extent, out to where the occupancy across it ends
        lo, hi = float(t[inl].min()) - 2.0, float(t[inl].max()) + 2.0
        off = _perp(rest, c, u)
        along = (t >= lo) & (t <= hi)
        half = inlier_px
        while half < 12.0 and np.count_nonzero(along & (np.abs(off) > half) & (np.abs(off) <= half + 1.0)) \
                >= 0.25 * np.count_nonzero(inl):
            half += 1.0
        in_strip = along & (np.abs(off) <= half + inlier_px)
        lines.append(_Line(c, u, rest[inl], rest[in_strip]))
        rest = rest[~in_strip]
    return lines


def _intersection(lines: list[_Line]) -> np.ndarray | None:
    """The point nearest all lines in least squares (None for parallel lines)."""
    A = np.zeros((2, 2))
    b = np.zeros(2)
    for ln in lines:
        n = np.array([ln.d[1], -ln.d[0]])
        A += np.outer(n, n)
        b += np.outer(n, n) @ ln.centre
    if abs(np.linalg.det(A)) < 1e-6:
        return None
    return np.linalg.solve(A, b)


def _tips_around(pts: np.ndarray, hub: np.ndarray, window: tuple[int, int, int, int], min_blade_px: float,
                 n_blades: int = 3, min_apart_deg: float = 60.0, cut_deg: float = 5.0,
                 tower_deg: float = 8.0, min_share: float = 0.55, mask: np.ndarray | None = None,
                 min_solid: float = 0.7) -> list[np.ndarray]:
    """The blade tips about ``hub``: the object pixels' farthest reach per degree of direction is a profile with a
    spike for each blade; the ``n_blades`` highest spikes at least ``min_apart_deg`` apart, each tip at its
    farthest pixel, half a pixel further out (to its edge). Spikes within ``tower_deg`` of straight down are the
    tower's (a blade in front of it hides); one that ends at the window's edge (a blade cut by the horizon) is no tip
    and keeps only ``cut_deg`` about it from the others; one shorter than ``min_blade_px`` or than ``min_share`` of
    the longest tip's reach is none either. With the window's ``mask``, a blade runs solid from the hub to its tip:
    a spike whose straight path from the hub is object on less than ``min_solid`` of its length (something behind
    the rotor that touches it in the image, another turbine's tower) is passed over."""
    rel = pts - hub
    r = np.hypot(rel[:, 0], rel[:, 1])
    deg = (np.degrees(np.arctan2(rel[:, 0], -rel[:, 1])) % 360.0).astype(int) % 360
    far = np.full(360, -1.0)
    np.maximum.at(far, deg, r)
    u0, v0, u1, v1 = window
    tips: list[np.ndarray] = []
    blocked: list[tuple[int, float]] = []  # (direction, half width deg) no further spike may take
    for b in np.argsort(-far):
        if len(tips) == n_blades or far[b] < min_blade_px:
            break
        if any(abs((int(b) - a + 180) % 360 - 180) < w for a, w in blocked):
            continue
        i = int(np.flatnonzero(deg == b)[np.argmax(r[deg == b])])
        p = pts[i] + 0.5 * rel[i] / max(r[i], 1e-9)
        if mask is not None and _solid(mask, (u0, v0), hub, p) < min_solid:
            continue
        down = abs(int(b) - 180) < tower_deg  # the tower, and a blade in front of it hides
        if not down and u0 + 1.5 <= p[0] <= u1 - 2.5 and v0 + 1.5 <= p[1] <= v1 - 2.5:
            tips.append(p)
            blocked.append((int(b), min_apart_deg))
        else:  # the tower, or cut by the window (a blade past the horizon)
            blocked.append((int(b), tower_deg if down else cut_deg))
    # blades are of one length (a blade across the view foreshortened to no less than about 0.6 of it): a shorter
    # spike is the nacelle's or the tower top's edge
    longest = max((float(np.hypot(*(p - hub))) for p in tips), default=0.0)
    return [p for p in tips if float(np.hypot(*(p - hub))) >= min_share * longest]


def _solid(mask: np.ndarray, origin: tuple[int, int], a: np.ndarray, b: np.ndarray) -> float:
    """The share of the straight path from ``a`` to ``b`` (its outer 85 %, past the hub's blob) along which the
    window's mask (top-left pixel ``origin``) has an object pixel within one pixel."""
    import cv2

    n = max(8, int(np.hypot(*(b - a))))
    uv = a + np.linspace(0.15, 1.0, n, endpoint=False)[:, None] * (b - a) - origin
    # the mask one pixel larger each way, each pixel set where an object pixel lies within one of it
    near = cv2.dilate(np.pad(mask, 1).astype(np.uint8), np.ones((3, 3), np.uint8))
    i, j = np.rint(uv[:, 1]).astype(int) + 1, np.rint(uv[:, 0]).astype(int) + 1
    inside = (i >= 0) & (i < near.shape[0]) & (j >= 0) & (j < near.shape[1])
    return int(np.count_nonzero(near[i[inside], j[inside]])) / n


def _connected_to(mask: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """The mask's pixels (u, v; float) of the structure at ``uv``: its 8-connected part, gaps of a pixel bridged (a
    thin tip breaks up), nearest ``uv``; specks of a textured background elsewhere are left out."""
    import cv2

    n, lab = cv2.connectedComponents(cv2.dilate(mask.astype(np.uint8), np.ones((3, 3), np.uint8)), connectivity=8)
    vs, us = np.nonzero(mask)
    if len(us) == 0 or n < 2:
        return np.zeros((0, 2))
    ids = lab[vs, us]
    d2 = (us - uv[0]) ** 2 + (vs - uv[1]) ** 2
    keep = ids == ids[int(np.argmin(d2))]
    return np.column_stack([us[keep], vs[keep]]).astype(float)


def _plausible_hub(hub: np.ndarray, group: list[_Line], box_xyxy: tuple[float, float, float, float]) -> bool:
    """Lines that meet at a hub: the point lies in the box, and each line's strip starts near it (a blade runs out
    from the hub; two far parallel lines meet far away)."""
    if not (box_xyxy[0] <= hub[0] <= box_xyxy[2] and box_xyxy[1] <= hub[1] <= box_xyxy[3]):
        return False
    for ln in group:
        t = np.abs((ln.strip - hub) @ ln.d)
        if float(t.min()) > max(10.0, 0.5 * float(t.max())):
            return False
    return True


def measure_still_rotor(gray: np.ndarray, box_xyxy: tuple[float, float, float, float], sky_end_v: float | None = None,
                        min_contrast: float = 3.0, vertical_deg: float = 5.0, meet_px: float = 4.5,
                        min_blade_px: float = 12.0) -> StillRotor | None:
    """The hub, the tips and the blade length of a still rotor inside the detection box (module docstring).

    ``sky_end_v``: the first image row left out (the horizon); ``meet_px``: the most a blade line may pass from
    the hub; ``min_blade_px``: the shortest blade accepted. None where fewer than two blades are found, they do not
    meet, or no tip lies above the hub."""
    mask, u0, v0 = object_mask(gray, box_xyxy, min_contrast, sky_end_v)
    vs, us = np.nonzero(mask)
    if len(us) < 30:
        return None
    pts = np.column_stack([us + u0, vs + v0]).astype(float)
    lines = fit_lines(pts)
    sin_v = math.sin(math.radians(vertical_deg))
    slanted = [ln for ln in lines if abs(ln.d[0]) >= sin_v]  # the upright ones: the tower, a blade along it
    best: tuple[float, np.ndarray, list[_Line]] | None = None
    # the blades: two or three slanted lines that meet (the nacelle's edges or a neighbour's blade do not)
    for i in range(len(slanted)):
        for j in range(i + 1, len(slanted)):
            pair = [slanted[i], slanted[j]]
            hub = _intersection(pair)
            if hub is None or not _plausible_hub(hub, pair, box_xyxy):
                continue
            more = sorted((ln for k, ln in enumerate(slanted) if k not in (i, j)
                           and abs(_perp(hub[None], ln.centre, ln.d)[0]) <= meet_px
                           and _plausible_hub(hub, [ln], box_xyxy)), key=lambda ln: -len(ln.pts))
            group = pair + more[:1]
            hub = _intersection(group)
            if hub is None:
                continue
            rms = float(np.sqrt(np.mean([_perp(hub[None], ln.centre, ln.d)[0] ** 2 for ln in group])))
            score = sum(len(ln.pts) for ln in group) / (1.0 + rms)
            if best is None or score > best[0]:
                best = (score, hub, group)
    if best is None:
        return None
    _, hub, group = best
    h_win, w_win = mask.shape
    tips = _tips_around(_connected_to(mask, hub - (u0, v0)) + (u0, v0), hub, (u0, v0, u0 + w_win, v0 + h_win),
                        min_blade_px, mask=mask)
    if len(tips) < 2:
        return None
    tips_a = np.array(tips)
    if len(tips) == 3:  # the three tips lie 120 deg apart around the hub: their mean is the hub
        hub = tips_a.mean(axis=0)
    got = _blade_length(tips_a - hub)
    if got is None:
        return None
    blade, beta0 = got
    rms = float(np.sqrt(np.mean([_perp(hub[None], ln.centre, ln.d)[0] ** 2 for ln in group])))
    return StillRotor(hub_uv=(float(hub[0]), float(hub[1])), tips_uv=tuple((float(a), float(b)) for a, b in tips),
                      blade_px=blade, beta0_rad=beta0, hub_rms_px=rms)


def _blade_length(rel: np.ndarray) -> tuple[float, float] | None:
    """The blade length ``l`` (px) and the angle ``beta`` of the first tip (rad, from up, clockwise as eq. 8) from
    two or three tips relative to the hub. Blade ``k`` sits ``m_k * 120 deg`` on in the rotor: its rise
    ``-dv = l cos(beta + m_k 120)`` is linear in ``(l cos beta, l sin beta)``; its column ``du = c l sin(beta + m_k
    120)`` with ``c`` the cosine of the angle the disc is seen at (negative from behind). The tips' order around
    the hub in the image gives the slots up to the sense of rotation; both senses are solved and the one whose
    columns fit with ``|c| <= 1.05`` best is kept."""
    theta = np.arctan2(rel[:, 0], -rel[:, 1])
    order = np.argsort(theta)
    rel = rel[order]
    rise, du = -rel[:, 1], rel[:, 0]
    best: tuple[float, float, float] | None = None
    for sense in (1, -1):
        m = np.arange(len(rel)) * sense * 2.0 * math.pi / 3.0
        A = np.column_stack([np.cos(m), -np.sin(m)])
        (p, q), *_ = np.linalg.lstsq(A, rise, rcond=None)
        ll, beta = float(math.hypot(p, q)), float(math.atan2(q, p))
        horiz = ll * np.sin(beta + m)
        denom = float(horiz @ horiz)
        if ll <= 0.0 or denom < 1e-9:
            continue
        c = float(horiz @ du) / denom
        res = float(np.sum((rise - A @ np.array([p, q])) ** 2) + np.sum((du - c * horiz) ** 2))
        if abs(c) <= 1.05 and (best is None or res < best[0]):
            # beta of the tip that came first in the image's order is the one of the caller's first tip
            k0 = int(np.flatnonzero(order == 0)[0])
            best = (res, ll, float(math.remainder(beta + m[k0], 2.0 * math.pi)))
    return None if best is None else (best[1], best[2])


def upper_tip_point(gray: np.ndarray, tip_uv: np.ndarray, hub_uv: np.ndarray, search_px: float = 12.0,
                    min_contrast: float = 3.0) -> tuple[float, float] | None:
    """The highest tip of a still rotor near its predicted pixel ``tip_uv`` (its blade runs down from it towards
    ``hub_uv``): in a window ``search_px`` about the prediction, the object pixels (as :func:`object_mask`) of the
    structure that runs farthest towards the hub (the blade; specks do not; gaps of a pixel bridged); the tip is its topmost
    pixel, half a pixel above (its edge), the column of that row's pixels. None where nothing of it is in the
    window, or it reaches the window's top (the tip lies above it)."""
    import cv2

    g = np.asarray(gray)
    if g.ndim != 2:
        raise ValueError(f"expected a grey image, got shape {g.shape}")
    tu, tv = float(tip_uv[0]), float(tip_uv[1])
    if not (math.isfinite(tu) and math.isfinite(tv)):
        return None
    r = search_px
    mask, u0, v0 = object_mask(g, (tu - r, tv - r, tu + r, tv + r), min_contrast, pad_px=0)
    if mask.size == 0 or not mask.any():
        return None
    # parts one pixel apart join (a thin tip breaks up); the pixels themselves are the mask's
    n, lab = cv2.connectedComponents(cv2.dilate(mask.astype(np.uint8), np.ones((3, 3), np.uint8)), connectivity=8)
    d = np.asarray(hub_uv, float) - (tu, tv)
    d /= max(float(np.hypot(*d)), 1e-9)
    best = None
    for k in range(1, n):
        vs, us = np.nonzero((lab == k) & mask)
        reach = float(np.max((us + u0 - tu) * d[0] + (vs + v0 - tv) * d[1]))  # how far towards the hub it runs
        if best is None or reach > best[0]:
            best = (reach, us, vs)
    if best is None or best[0] < 0.5 * r:  # nothing runs from the window's middle towards the hub: no blade
        return None
    _, us, vs = best
    top = int(vs.min())
    if top == 0 and v0 > 0:
        return None
    return float(np.mean(us[vs == top]) + u0), float(top + v0 - 0.5)
