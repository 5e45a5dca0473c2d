"""Top-point accuracy on rendered frames: the row error of ``companion.perception.pipeline.top_point`` against the
renderer's true top, over the poses of the climb and the refinement (level camera at 48 m and 21 m from the tower,
from 1 m below to 1 m above its top, 0.6 m either side of its axis), per world and sun.

    .venv/bin/python bench/top_point_accuracy.py [--worlds paper tower_test fleet] [--suns 200,50 160,45 110,30]

The box is the renderer's (the detector's box was measured to give the same top: the search window grows above
it). Prints mean, RMS and largest |error| (px) per world and sun, and over all; a row error of 1 px is 0.15 m of
height at 48 m and 0.07 m at 21 m. Truth is read here only: the benchmark scores, the companion never sees it.
"""

from __future__ import annotations

import argparse

import numpy as np

from companion.estimation.camera_model import PinholeCamera
from companion.estimation.pose import Pose
from companion.perception.pipeline import top_in_horizon_band, top_point
from configs.camera import load_camera
from configs.perception import load_perception
from configs.world import ElectricTower, load_world
from sitl.camera.renderer import Renderer

DEPTHS_M = (48.0, 21.0)
HEIGHT_OFFSETS_M = (-1.0, -0.5, -0.25, 0.0, 0.25, 0.5, 1.0)  # camera altitude less the top's
LATERAL_M = (-0.6, -0.3, 0.0, 0.3, 0.6)


LEVEL = np.eye(3)


def errors(world, renderer: Renderer, cam: PinholeCamera, pcfg) -> list[float]:
    """Row errors (measured - true, px) of the top point of each tower of ``world`` over the benchmark's poses,
    as the mission measures it: from below or level with the top (the climb) on the whole window; from above (the
    refinement, the top known) with the horizon's band masked, and no top while the top lies in it (skipped)."""
    out = []
    for t in (x for x in world.targets if isinstance(x, ElectricTower)):
        for d in DEPTHS_M:
            for dz in HEIGHT_OFFSETS_M:
                for de in LATERAL_M:
                    pos = np.array([t.base_ned_m[0] - d, t.base_ned_m[1] + de, -(t.height_m + dz)])
                    f = renderer.render(pos, np.array([1.0, 0.0, 0.0, 0.0]), 0.0, with_labels=True)
                    lab = next((lb for lb in f.labels if lb.name == t.name), None)
                    if lab is None or lab.top_px is None:
                        continue
                    R = None
                    if dz > 0.0:  # looking down on the top: the refinement's mask
                        pose = Pose(0.0, pos, np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]), np.zeros(3))
                        if top_in_horizon_band(np.asarray(lab.top_ned_m), pose, cam, pcfg):
                            continue
                        R = LEVEL
                    got = top_point(np.ascontiguousarray(f.rgb[..., ::-1]), lab.box_cxcywh_px, cam, pcfg, R)
                    out.append(np.nan if got is None else got[1] - lab.top_px[1])
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--worlds", nargs="+", default=["paper", "tower_test", "fleet"])
    ap.add_argument("--suns", nargs="+", default=["world", "160,45", "110,30"],
                    help="sun azimuth,elevation in degrees; 'world': the world file's")
    a = ap.parse_args()
    cfg = load_camera("default")
    cam, pcfg = PinholeCamera.from_config(cfg), load_perception("default")
    print(f"{'world':>11} {'sun az,el':>10} {'n':>4} {'none':>4} {'mean px':>8} {'RMS px':>7} {'max px':>7}")
    every = []
    for name in a.worlds:
        base = load_world(name)
        for sun in a.suns:
            w = base
            if sun != "world":
                az, el = (float(v) for v in sun.split(","))
                w = base.model_copy(update={"light": base.light.model_copy(
                    update={"sun_azimuth_deg": az, "sun_elevation_deg": el})})
            e = np.array(errors(w, Renderer(w, cfg), cam, pcfg))
            ok = e[np.isfinite(e)]
            every.extend(ok.tolist())
            label = f"{w.light.sun_azimuth_deg:.0f},{w.light.sun_elevation_deg:.0f}"
            print(f"{name:>11} {label:>10} {len(e):>4} {int((~np.isfinite(e)).sum()):>4} {ok.mean():>+8.2f} "
                  f"{np.sqrt((ok ** 2).mean()):>7.2f} {np.abs(ok).max():>7.2f}")
    e = np.array(every)
    print(f"{'all':>11} {'':>10} {len(e):>4} {'':>4} {e.mean():>+8.2f} {np.sqrt((e ** 2).mean()):>7.2f} "
          f"{np.abs(e).max():>7.2f}")


if __name__ == "__main__":
    main()
