"""Object tracker (paper II "Object Tracking", III.D, Fig. 6): masked Canny points tracked by pyramidal
Lucas-Kanade with a forward-backward check, the box from the tracked points' extremes, and a constant-velocity
linear Kalman filter (filterpy) on the box centre, area and ratio (8 states); filtered ``(u, v)`` out for the EKF.

Boxes are eq. (1) ``(u, v, w, h)`` (px): centre and size. Time comes from frame stamps (s), never from a clock.
Kalman state ``x = [u, v, s, r, du, dv, ds, dr]`` with ``s = w h`` (px^2) and ``r = w / h``; measurement
``z = [u, v, s, r]``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from filterpy.kalman import KalmanFilter

from companion.perception.edges import box_window, masked_canny, to_gray
from configs.perception import EdgesConfig, TrackerConfig

Box = tuple[float, float, float, float]


def _valid_box(box: object) -> Box | None:
    if box is None:
        return None
    b = np.asarray(box, dtype=float).reshape(-1)
    if b.size != 4 or not np.all(np.isfinite(b)) or b[2] <= 0.0 or b[3] <= 0.0:
        return None
    return (float(b[0]), float(b[1]), float(b[2]), float(b[3]))


class BoxKalman:
    """Constant-velocity Kalman filter on ``[u, v, s, r]`` and their rates (8 states, paper III.D / SORT)."""

    def __init__(self, cfg: TrackerConfig) -> None:
        self.cfg = cfg
        self.kf = KalmanFilter(dim_x=8, dim_z=4)
        self.kf.H = np.hstack([np.eye(4), np.zeros((4, 4))])
        self.initialised = False

    @staticmethod
    def to_z(box: Box) -> np.ndarray:
        u, v, w, h = box
        return np.array([[u], [v], [w * h], [w / h]])

    def init(self, box: Box) -> None:
        c = self.cfg
        z = self.to_z(box)
        self.kf.x = np.vstack([z, np.zeros((4, 1))])
        s = float(z[2, 0])
        pos = [c.r_pos_px ** 2, c.r_pos_px ** 2, (c.r_area_rel * s) ** 2, c.r_ratio ** 2]
        vel = [(10 * c.r_pos_px) ** 2, (10 * c.r_pos_px) ** 2, (c.r_area_rel * s * 10) ** 2, (10 * c.r_ratio) ** 2]
        self.kf.P = np.diag(pos + vel)
        self.initialised = True

    def predict(self, dt_s: float) -> None:
        """``x' = F x``, ``F`` = constant velocity over ``dt_s``; ``Q`` = white-acceleration (continuous) noise."""
        c = self.cfg
        kf = self.kf
        F = np.eye(8)
        F[0:4, 4:8] = np.eye(4) * dt_s
        s = max(float(kf.x[2, 0]), 1.0)
        q = np.array([c.q_pos, c.q_pos, c.q_area_rel * s * s, c.q_ratio])
        Q = np.zeros((8, 8))
        for i in range(4):
            Q[i, i] = q[i] * dt_s ** 3 / 3.0
            Q[i, i + 4] = Q[i + 4, i] = q[i] * dt_s ** 2 / 2.0
            Q[i + 4, i + 4] = q[i] * dt_s
        kf.F, kf.Q = F, Q
        kf.predict()
        kf.x[2, 0] = max(kf.x[2, 0], 1.0)  # area and ratio stay positive
        kf.x[3, 0] = max(kf.x[3, 0], 1e-3)

    def update(self, box: Box) -> None:
        c = self.cfg
        s = max(float(self.kf.x[2, 0]), 1.0)
        R = np.diag([c.r_pos_px ** 2, c.r_pos_px ** 2, (c.r_area_rel * s) ** 2, c.r_ratio ** 2])
        self.kf.update(self.to_z(box), R=R)
        self.kf.x[2, 0] = max(self.kf.x[2, 0], 1.0)
        self.kf.x[3, 0] = max(self.kf.x[3, 0], 1e-3)

    @property
    def box(self) -> Box:
        u, v, s, r = (float(a) for a in self.kf.x[:4, 0])
        w = math.sqrt(s * r)
        return (u, v, w, s / w)


@dataclass(frozen=True)
class TrackState:
    """One tracker output. ``status``: tracking | coasting (Kalman only) | lost | idle.

    ``box_measured``: from the tracked points' extremes (None when not measured this frame); ``box``: Kalman
    filtered; ``uv``: its centre, the EKF's measurement (None when lost); ``needs_detection``: too few points.
    """

    status: str
    box: Box | None
    box_measured: Box | None
    uv: tuple[float, float] | None
    n_points: int
    needs_detection: bool


class Tracker:
    """Canny-seeded pyramidal LK + box Kalman filter. Never raises on bad frames or boxes: it reports a status.

    Each frame: LK forward and backward (forward-backward error gate), then one similarity transform from the
    seed positions to the current ones (RANSAC): points that do not move with the object (background edges in
    the box, points slipping along edges) drop out. The measured box is the min/max of the seeded points (paper
    II): the surviving points where they were tracked, the lost ones carried by that transform, so the box does
    not shrink as outline points are lost; it keeps the margins the seed box had over the points' extremes.
    """

    def __init__(self, cfg: TrackerConfig, edges_cfg: EdgesConfig) -> None:
        self.cfg = cfg
        self.edges_cfg = edges_cfg
        self.kalman = BoxKalman(cfg)
        self.win = (cfg.win_px, cfg.win_px)
        self.criteria = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, cfg.max_iter, cfg.eps)
        self._reset_state()

    def _reset_state(self) -> None:
        self._seed_all = np.zeros((0, 2), np.float32)   # seed positions of every seeded point
        self._alive = np.zeros(0, np.int64)              # indices of the points still tracked
        self.points = np.zeros((0, 1, 2), np.float32)    # their current positions (LK layout)
        self._prev: np.ndarray | None = None
        self._shape: tuple[int, int] | None = None
        self._t: float | None = None
        self._margins = np.zeros(4)
        self._coast = 0
        self.kalman.initialised = False
        self.status = "idle"

    def reset(self) -> None:
        """Drop the track."""
        self._reset_state()

    def _seed(self, gray: np.ndarray, box: Box) -> bool:
        """Masked Canny points inside ``box``; remembers how the box exceeds the points' extremes."""
        res = masked_canny(gray, box, self.edges_cfg, with_contours=False)
        if len(res.points) < self.cfg.min_points:
            return False
        pts = res.points.reshape(-1, 2).astype(np.float32)
        self._seed_all = pts.copy()
        self._alive = np.arange(len(pts))
        self.points = pts.reshape(-1, 1, 2).copy()
        x0, y0, x1, y1 = self._extremes(pts)
        u, v, w, h = box
        ew, eh = max(x1 - x0, 1.0), max(y1 - y0, 1.0)
        self._margins = np.clip(np.array([(x0 - (u - w / 2)) / ew, (y0 - (v - h / 2)) / eh,
                                          ((u + w / 2) - x1) / ew, ((v + h / 2) - y1) / eh]), 0.0, 1.0)
        return True

    @staticmethod
    def _extremes(pts: np.ndarray) -> np.ndarray:
        p = pts.reshape(-1, 2)
        return np.array([p[:, 0].min(), p[:, 1].min(), p[:, 0].max() + 1.0, p[:, 1].max() + 1.0])

    def _measured_box(self, A: np.ndarray | None) -> Box:
        """Min/max of all seeded points (tracked, or carried by the seed->now similarity ``A``), plus margins."""
        allp = self.points.reshape(-1, 2)
        if A is not None and len(self._seed_all) > len(allp):
            carried = self._seed_all @ A[:, :2].T + A[:, 2]
            carried[self._alive] = allp
            allp = carried
        x0, y0, x1, y1 = self._extremes(allp)
        ew, eh = max(x1 - x0, 1.0), max(y1 - y0, 1.0)
        m = self._margins
        x0, y0, x1, y1 = x0 - m[0] * ew, y0 - m[1] * eh, x1 + m[2] * ew, y1 + m[3] * eh
        return ((x0 + x1) / 2.0, (y0 + y1) / 2.0, x1 - x0, y1 - y0)

    def _state(self, status: str, measured: Box | None, needs: bool) -> TrackState:
        self.status = status
        if status == "lost" or not self.kalman.initialised:
            return TrackState(status, None, measured, None, int(len(self.points)), needs)
        b = self.kalman.box
        if not all(math.isfinite(a) for a in b):
            self._reset_state()
            return TrackState("lost", None, None, None, 0, True)
        return TrackState(status, b, measured, (b[0], b[1]), int(len(self.points)), needs)

    def start(self, image: np.ndarray, box_uvwh, t_s: float) -> TrackState:
        """Begin a track on a detector box (eq. 1). A bad box or a box with too few edges gives ``lost``."""
        self._reset_state()
        try:
            gray = to_gray(image)
        except ValueError:
            return self._state("lost", None, True)
        box = _valid_box(box_uvwh)
        h, w = gray.shape
        if box is None or box_window(box, w, h) is None or not math.isfinite(t_s) or not self._seed(gray, box):
            self._reset_state()
            return self._state("lost", None, True)
        self.kalman.init(box)
        self._prev, self._shape, self._t = gray, gray.shape, float(t_s)
        return self._state("tracking", box, False)

    def update(self, image: np.ndarray, t_s: float, detection_box=None) -> TrackState:
        """Track into the next frame. ``detection_box`` (eq. 1), when given, re-seeds the points and updates the
        Kalman filter directly (the detector's re-seed when too few points survive)."""
        det = _valid_box(detection_box)
        if self.status in ("idle", "lost") and det is None:
            return self._state(self.status, None, True)
        try:
            gray = to_gray(image)
        except ValueError:
            return self._coast_or_lose()
        if det is not None and (self.status in ("idle", "lost") or self._shape != gray.shape):
            return self.start(gray, det, t_s)
        if self._shape != gray.shape or self._prev is None:
            return self._coast_or_lose()
        dt = (float(t_s) - self._t) if (self._t is not None and math.isfinite(t_s)) else math.nan
        if not math.isfinite(dt) or dt <= 0.0:
            dt = 1e-3  # out-of-order or repeated stamp: predict (almost) nothing
        else:
            self._t = float(t_s)
        A = self._track(self._prev, gray)
        self._prev = gray
        self.kalman.predict(dt)
        if det is not None:  # detector re-seed
            self._seed(gray, det)
            self.kalman.update(det)
            self._coast = 0
            return self._state("tracking", det, False)
        if len(self.points) < self.cfg.min_points:
            return self._coast_or_lose()
        measured = self._measured_box(A)
        self.kalman.update(measured)
        self._coast = 0
        if len(self.points) < self.cfg.refresh_fraction * len(self._seed_all):
            # fresh Canny points in the measured box; the margins are re-fitted to that box so its extent carries
            # over even where the object shows few edges (e.g. a lattice in front of textured ground)
            self._seed(gray, measured)
        return self._state("tracking", measured, False)

    def _coast_or_lose(self) -> TrackState:
        self._coast += 1
        if self._coast > self.cfg.max_coast_frames or not self.kalman.initialised:
            self._reset_state()
            return self._state("lost", None, True)
        return self._state("coasting", None, True)

    def _track(self, g0: np.ndarray, g1: np.ndarray) -> np.ndarray | None:
        """LK forward and backward, the forward-backward gate, in-image check and the seed->now similarity
        RANSAC; updates the surviving points and returns the similarity (2x3) or None."""
        p0 = self.points
        if len(p0) == 0:
            return None
        c = self.cfg
        p1, st1, _ = cv2.calcOpticalFlowPyrLK(g0, g1, p0, None, winSize=self.win, maxLevel=c.max_level,
                                              criteria=self.criteria)
        if p1 is None:
            self._alive, self.points = self._alive[:0], p0[:0]
            return None
        pr, st2, _ = cv2.calcOpticalFlowPyrLK(g1, g0, p1, None, winSize=self.win, maxLevel=c.max_level,
                                              criteria=self.criteria)
        fb = np.linalg.norm((p0 - pr).reshape(-1, 2), axis=1)
        q = p1.reshape(-1, 2)
        h, w = g1.shape
        ok = ((st1.ravel() == 1) & (st2.ravel() == 1) & (fb < c.fb_max_px) & np.all(np.isfinite(q), axis=1)
              & (q[:, 0] >= 0) & (q[:, 0] <= w - 1) & (q[:, 1] >= 0) & (q[:, 1] <= h - 1))
        A = None
        if ok.sum() >= 4:
            A, inl = cv2.estimateAffinePartial2D(self._seed_all[self._alive][ok], q[ok], method=cv2.RANSAC,
                                                 ransacReprojThreshold=c.ransac_px, maxIters=200)
            if inl is not None:
                idx = np.flatnonzero(ok)
                ok[idx[inl.ravel() == 0]] = False
            if A is not None and not np.all(np.isfinite(A)):
                A = None
        self._alive = self._alive[ok]
        self.points = p1[ok].reshape(-1, 1, 2).astype(np.float32)
        return A
