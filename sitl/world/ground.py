"""Procedural, tileable ground texture (grass and soil patches) as an RGB uint8 image."""

from __future__ import annotations

import cv2
import numpy as np

from configs.world import Ground


def tileable_noise(size: int, cells: int, rng: np.random.Generator) -> np.ndarray:
    """(size, size) float32 smooth value noise in [0, 1) that tiles seamlessly (``cells`` lattice cells)."""
    grid = rng.random((cells, cells)).astype(np.float32)
    tiled = np.tile(grid, (3, 3))
    big = cv2.resize(tiled, (3 * size, 3 * size), interpolation=cv2.INTER_CUBIC)
    return big[size:2 * size, size:2 * size]


def fractal_noise(size: int, rng: np.random.Generator, octaves: int = 5, base_cells: int = 4) -> np.ndarray:
    """Sum of octaves of :func:`tileable_noise`, normalised to [0, 1]."""
    acc = np.zeros((size, size), np.float32)
    amp, total = 1.0, 0.0
    for o in range(octaves):
        acc += amp * tileable_noise(size, base_cells * 2 ** o, rng)
        total += amp
        amp *= 0.5
    acc /= total
    lo, hi = float(acc.min()), float(acc.max())
    return (acc - lo) / max(hi - lo, 1e-6)


def texture(g: Ground, seed: int, size: int = 512) -> np.ndarray:
    """(size, size, 3) uint8 RGB: mix of ``color_a`` and ``color_b`` by fractal noise, with fine grain."""
    rng = np.random.default_rng(seed)
    mix = fractal_noise(size, rng, octaves=5, base_cells=3)
    grain = fractal_noise(size, rng, octaves=3, base_cells=64)
    a, b = np.asarray(g.color_a, np.float32), np.asarray(g.color_b, np.float32)
    m = np.clip((mix - 0.5) * (1.0 + 3.0 * g.detail) + 0.5, 0.0, 1.0)[..., None]
    rgb = a * (1.0 - m) + b * m
    rgb *= (1.0 + g.detail * 0.35 * (grain[..., None] - 0.5))
    return (np.clip(rgb, 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)
