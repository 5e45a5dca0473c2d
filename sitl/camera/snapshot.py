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
    if args.labels_out:
        with open(args.labels_out, "w") as fh:
            json.dump(_clean([lab.to_dict() for lab in f.labels]), fh, indent=1)
    vis = ", ".join(f"{lab.name} ({lab.cls}) box {tuple(round(x, 1) for x in lab.box_xyxy_px)}" for lab in f.labels)
    print(f"snapshot: wrote {args.out} ({cam.width}x{cam.height}); visible: {vis or 'nothing'}")
    return 0
