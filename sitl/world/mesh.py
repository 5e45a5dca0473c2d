"""Triangle meshes as NumPy arrays and the primitives the world is built from.

A :class:`Mesh` is a triangle soup (no index buffer): ``pos`` (N,3), ``nrm`` (N,3), ``col`` (N,3) float32,
``N`` a multiple of 3, in whatever frame the caller builds it (NED metres for static geometry, a local frame for
parts that move). Triangles are oriented so that their winding normal ``(b-a) x (c-a)`` points along the vertex
normals (outwards), which lets the renderer cull back faces of closed meshes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

F32 = np.float32


@dataclass
class Mesh:
    pos: np.ndarray
    nrm: np.ndarray
    col: np.ndarray

    @property
    def n_triangles(self) -> int:
        return len(self.pos) // 3

    def transformed(self, R: np.ndarray, t: np.ndarray) -> "Mesh":
        """``p' = R p + t`` (R a rotation), normals rotated."""
        R = np.asarray(R, dtype=np.float64)
        return Mesh((self.pos @ R.T + np.asarray(t)).astype(F32), (self.nrm @ R.T).astype(F32), self.col)

    def interleaved(self) -> np.ndarray:
        """(N, 9) float32: position, normal, colour per vertex (the renderer's vertex format)."""
        return np.hstack([self.pos, self.nrm, self.col]).astype(F32)


def empty() -> Mesh:
    z = np.zeros((0, 3), F32)
    return Mesh(z, z.copy(), z.copy())


def merge(meshes: list[Mesh]) -> Mesh:
    """Concatenate meshes."""
    meshes = [m for m in meshes if len(m.pos)]
    if not meshes:
        return empty()
    return Mesh(*(np.concatenate([getattr(m, k) for m in meshes]).astype(F32) for k in ("pos", "nrm", "col")))


def _orient(pos: np.ndarray, nrm: np.ndarray) -> None:
    """Swap vertices b and c of triangles whose winding disagrees with their vertex normals (in place)."""
    a, b, c = pos[0::3], pos[1::3], pos[2::3]
    wn = np.cross(b - a, c - a)
    avg = nrm[0::3] + nrm[1::3] + nrm[2::3]
    flip = np.einsum("ij,ij->i", wn, avg) < 0.0
    if np.any(flip):
        idx = np.nonzero(flip)[0] * 3
        for arr in (pos, nrm):
            tmp = arr[idx + 1].copy()
            arr[idx + 1] = arr[idx + 2]
            arr[idx + 2] = tmp


def from_triangles(pos: np.ndarray, nrm: np.ndarray, color) -> Mesh:
    """Build a mesh from (N,3) vertices and normals, one colour; orients the triangles."""
    pos = np.ascontiguousarray(pos, dtype=F32).reshape(-1, 3)
    nrm = np.ascontiguousarray(nrm, dtype=F32).reshape(-1, 3)
    _orient(pos, nrm)
    col = np.broadcast_to(np.asarray(color, dtype=F32), pos.shape).copy()
    return Mesh(pos, nrm, col)


def _frame_from_axis(axis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors orthogonal to ``axis`` and to each other."""
    axis = axis / np.linalg.norm(axis)
    helper = np.array([0.0, 0.0, 1.0]) if abs(axis[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    u = np.cross(axis, helper)
    u /= np.linalg.norm(u)
    return u, np.cross(axis, u)


def frustum(p0, p1, r0: float, r1: float, color, segments: int = 16, caps: bool = True) -> Mesh:
    """Tapered tube (truncated cone) from ``p0`` (radius ``r0``) to ``p1`` (radius ``r1``), smooth sides."""
    p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
    ax = p1 - p0
    length = float(np.linalg.norm(ax))
    ax /= length
    u, v = _frame_from_axis(ax)
    th = np.linspace(0.0, 2.0 * np.pi, segments + 1)
    ring = np.cos(th)[:, None] * u + np.sin(th)[:, None] * v  # (S+1,3)
    slope = (r0 - r1) / length
    n_side = ring + slope * ax
    n_side /= np.linalg.norm(n_side, axis=1, keepdims=True)
    b = p0 + r0 * ring
    t = p1 + r1 * ring
    P, N = [], []
    for i in range(segments):
        quad = [b[i], b[i + 1], t[i + 1], b[i], t[i + 1], t[i]]
        nq = [n_side[i], n_side[i + 1], n_side[i + 1], n_side[i], n_side[i + 1], n_side[i]]
        P += quad
        N += nq
        if caps:
            if r0 > 1e-6:
                P += [p0, b[i + 1], b[i]]
                N += [-ax] * 3
            if r1 > 1e-6:
                P += [p1, t[i], t[i + 1]]
                N += [ax] * 3
    return from_triangles(np.array(P), np.array(N), color)


def _hexahedron(corners: np.ndarray, color) -> Mesh:
    """Six flat faces of a (possibly tapered) box given 8 corners: 0-3 one end, 4-7 the other, same order."""
    faces = [(0, 1, 2, 3), (4, 7, 6, 5), (0, 4, 5, 1), (1, 5, 6, 2), (2, 6, 7, 3), (3, 7, 4, 0)]
    centre = corners.mean(axis=0)
    P, N = [], []
    for f in faces:
        q = corners[list(f)]
        n = np.cross(q[1] - q[0], q[2] - q[0])
        if np.linalg.norm(n) < 1e-12:
            n = np.cross(q[2] - q[0], q[3] - q[0])
        n = n / (np.linalg.norm(n) + 1e-12)
        if np.dot(n, q.mean(axis=0) - centre) < 0:
            n = -n
        P += [q[0], q[1], q[2], q[0], q[2], q[3]]
        N += [n] * 6
    return from_triangles(np.array(P), np.array(N), color)


def box(center, half_extents, color, R: np.ndarray | None = None) -> Mesh:
    """Box with half extents (hx, hy, hz) along the columns of ``R`` (identity: NED axes), flat faces."""
    h = np.asarray(half_extents, float)
    s = np.array([[-1, -1, -1], [1, -1, -1], [1, 1, -1], [-1, 1, -1],
                  [-1, -1, 1], [1, -1, 1], [1, 1, 1], [-1, 1, 1]], float) * h
    R = np.eye(3) if R is None else np.asarray(R, float)
    return _hexahedron(s @ R.T + np.asarray(center, float), color)


def beam(p0, p1, width: float, color, depth: float | None = None) -> Mesh:
    """Square-section member of ``width`` (and ``depth``) from ``p0`` to ``p1`` (lattice legs, braces, arms)."""
    p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
    ax = p1 - p0
    u, v = _frame_from_axis(ax)
    hu, hv = width / 2.0, (depth if depth is not None else width) / 2.0
    offs = [(-hu, -hv), (hu, -hv), (hu, hv), (-hu, hv)]
    c0 = np.array([p0 + a * u + b * v for a, b in offs])
    c1 = np.array([p1 + a * u + b * v for a, b in offs])
    return _hexahedron(np.vstack([c0, c1]), color)


def loft(sections: list[np.ndarray], normals: list[np.ndarray], color, cap_ends: bool = True) -> Mesh:
    """Skin consecutive closed cross-sections (each (K,3), same K) into a surface, with flat end caps."""
    P, N = [], []
    for s0, s1, n0, n1 in zip(sections[:-1], sections[1:], normals[:-1], normals[1:]):
        k = len(s0)
        for i in range(k):
            j = (i + 1) % k
            P += [s0[i], s0[j], s1[j], s0[i], s1[j], s1[i]]
            N += [n0[i], n0[j], n1[j], n0[i], n1[j], n1[i]]
    if cap_ends:
        for s, sign in ((sections[0], -1.0), (sections[-1], 1.0)):
            c = s.mean(axis=0)
            other = sections[1] if sign < 0 else sections[-2]
            n = c - other.mean(axis=0)
            n /= np.linalg.norm(n) + 1e-12
            for i in range(len(s)):
                P += [c, s[i], s[(i + 1) % len(s)]]
                N += [n] * 3
    return from_triangles(np.array(P), np.array(N), color)


def tube_polyline(points: np.ndarray, radius: float, color, sides: int = 4) -> Mesh:
    """Thin tube along a polyline (conductors): ``sides``-gon cross-section, no caps."""
    pts = np.asarray(points, float)
    secs, nrms = [], []
    for i in range(len(pts)):
        d = pts[min(i + 1, len(pts) - 1)] - pts[max(i - 1, 0)]
        u, v = _frame_from_axis(d)
        th = np.arange(sides) * 2.0 * np.pi / sides
        ring = np.cos(th)[:, None] * u + np.sin(th)[:, None] * v
        secs.append(pts[i] + radius * ring)
        nrms.append(ring)
    return loft(secs, nrms, color, cap_ends=False)
