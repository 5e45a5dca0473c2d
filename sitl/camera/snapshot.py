"""``python -m sitl snapshot``: render one camera frame of a world from a pose to a PNG.

Example: ``python -m sitl snapshot --world paper --position 0,0,-20 --yaw-deg 0 --pitch-deg 10 --out frame.png``
(NED metres about home; Euler ZYX degrees; ``--time-s`` sets the rotor angles; ``--depth-out`` writes the
depth as 16-bit PNG in centimetres (0 = sky), ``--mask-out`` the instance ids as 16-bit PNG, ``--labels-out``
the labels as JSON).
"""

from __future__ import annotations

import argparse
import json
import math
import sys

import cv2
import numpy as np


def _triple(s: str) -> list[float]:
    try:
        v = [float(x) for x in s.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected N,E,D in metres, got {s!r}") from None
    if len(v) != 3 or not all(math.isfinite(x) for x in v):
        raise argparse.ArgumentTypeError(f"expected three finite numbers N,E,D, got {s!r}")
    return v


PALETTE = np.array([[0, 0, 0], [230, 80, 80], [80, 150, 240], [240, 200, 60], [120, 220, 120], [200, 120, 220],
                    [80, 220, 220], [250, 150, 80]], np.uint8)


def panel(f) -> np.ndarray:
    """(H, 3W, 3) RGB: the frame with the targets' boxes, names, truth heights and top points | depth | mask."""
    rgb = f.rgb.copy()
    for lab in f.labels:
        if lab.height_m is None:
            continue
        x0, y0, x1, y1 = (int(round(v)) for v in lab.box_xyxy_px)
        col = (255, 60, 60) if lab.cls == "wind_turbine" else (60, 160, 255)
        cv2.rectangle(rgb, (x0, y0), (x1, y1), col, 2)
        if lab.top_px is not None:
            cv2.circle(rgb, (int(round(lab.top_px[0])), int(round(lab.top_px[1]))), 5, (255, 255, 0), 2)
        cv2.putText(rgb, f"{lab.name} {lab.height_m:.2f} m", (x0, max(12, y0 - 6)), cv2.FONT_HERSHEY_SIMPLEX, 0.5,
                    col, 1, cv2.LINE_AA)
    d = np.where(np.isfinite(f.depth_m), f.depth_m, 0.0)
    level = np.where(d > 0, 255.0 * (1.0 - np.clip(np.log(np.maximum(d, 1.0)) / np.log(400.0), 0.0, 1.0)), 0.0)
    depth = cv2.applyColorMap(level.astype(np.uint8), cv2.COLORMAP_TURBO)[..., ::-1].copy()
    depth[d == 0] = 0
    return np.hstack([rgb, depth, PALETTE[f.instance % len(PALETTE)]])


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--world", required=True, help="world name under configs/worlds/ or a YAML path")
    p.add_argument("--camera", default="default", help="camera name under configs/camera/ or a YAML path")
    p.add_argument("--position", required=True, type=_triple, help="N,E,D in metres about home (D < 0 is up)")
    p.add_argument("--yaw-deg", type=float, default=0.0)
    p.add_argument("--pitch-deg", type=float, default=0.0)
    p.add_argument("--roll-deg", type=float, default=0.0)
    p.add_argument("--time-s", type=float, default=0.0, help="simulator time (s since boot): rotor angles")
    p.add_argument("--out", required=True, help="PNG to write")
    p.add_argument("--depth-out", help="16-bit PNG of depth x_c in cm (0 = sky)")
    p.add_argument("--mask-out", help="16-bit PNG of instance ids (0 = none)")
    p.add_argument("--labels-out", help="JSON of the labels")
    p.add_argument("--panel-out", help="PNG of three panels: targets' boxes, truth heights and top points on the "
                                       "frame | depth (colour map, log scale) | instance mask")


def main(args: argparse.Namespace) -> int:
    from configs.camera import load_camera
    from configs.loader import ConfigError
    from configs.world import load_world
    from sitl.camera.renderer import Renderer, RendererUnavailable
    from sitl.camera.truth import _clean
    from sitl.dynamics.rotation import quat_from_euler

    try:
        world = load_world(args.world)
        cam = load_camera(args.camera)
    except ConfigError as exc:
        print(f"snapshot: {exc}", file=sys.stderr)
        return 2
    q = quat_from_euler(math.radians(args.roll_deg), math.radians(args.pitch_deg), math.radians(args.yaw_deg))
    try:
        with Renderer(world, cam) as r:
            f = r.render(np.array(args.position), q, args.time_s)
    except RendererUnavailable as exc:
        print(f"snapshot: {exc}", file=sys.stderr)
        return 3
    if not cv2.imwrite(args.out, cv2.cvtColor(f.rgb, cv2.COLOR_RGB2BGR)):
        print(f"snapshot: cannot write {args.out}", file=sys.stderr)
        return 4
    if args.depth_out:
        d = np.where(np.isfinite(f.depth_m), np.clip(f.depth_m * 100.0, 1, 65535), 0).astype(np.uint16)
        cv2.imwrite(args.depth_out, d)
    if args.mask_out:
        cv2.imwrite(args.mask_out, f.instance.astype(np.uint16))
    if args.panel_out:
        cv2.imwrite(args.panel_out, cv2.cvtColor(panel(f), cv2.COLOR_RGB2BGR))
    if args.labels_out:
        with open(args.labels_out, "w") as fh:
            json.dump(_clean([lab.to_dict() for lab in f.labels]), fh, indent=1)
    vis = ", ".join(f"{lab.name} ({lab.cls}) box {tuple(round(x, 1) for x in lab.box_xyxy_px)}" for lab in f.labels)
    print(f"snapshot: wrote {args.out} ({cam.width}x{cam.height}); visible: {vis or 'nothing'}")
    return 0
