"""A still rotor measured in single rendered frames: the hub, the blade length and the tip a blade straight up would
have (``companion/perception/still_rotor.py``) against the renderer's projection.

    JSBSIM_DEBUG=0 .venv/bin/python bench/still_rotor_accuracy.py [--step-deg 10]

The paper world's turbine (hub 50 m, blades 27.48 m) with its rotor stopped every ``--step-deg`` over one blade
spacing (120 deg), each seen from the approach stop's ranges: 143 m at 35 and 55 m of altitude (the second 4 deg
off the image centre), 120 m at 45 m (6 deg off). Prints each frame (hub error, blade length error, the
'Mercedes' tip's row error, tips seen, time) and a summary by the number of tips seen.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import cv2  # noqa: E402

from companion.perception.still_rotor import measure_still_rotor  # noqa: E402
from configs.camera import load_camera  # noqa: E402
from configs.world import load_world  # noqa: E402
from sitl.camera import pinhole  # noqa: E402
from sitl.camera.renderer import Renderer  # noqa: E402
from sitl.dynamics.rotation import quat_from_euler  # noqa: E402

VIEWS = [(143.0, 35.0, 0.0), (143.0, 55.0, 4.0), (120.0, 45.0, -6.0)]  # range (m), altitude (m), yaw off (deg)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--step-deg", type=float, default=10.0)
    args = ap.parse_args()
    cam = load_camera()
    base = load_world("paper")
    rows = []
    print("| rotor deg | range m | alt m | hub error px | blade px (true) | blade error | tip row error px | tips | ms |")
    print("|---|---|---|---|---|---|---|---|---|")
    for phase in np.arange(0.0, 120.0, args.step_deg):
        w = base.model_copy(deep=True)
        t = next(x for x in w.targets if x.kind == "wind_turbine")
        t.rotor_speed_rpm, t.rotor_phase_deg = 0.0, float(phase)
        with Renderer(w, cam) as r:
            for d, alt, dyaw in VIEWS:
                hub = np.array(t.hub_ned_m)
                yaw = math.radians(t.nacelle_yaw_deg)
                pos = np.array([hub[0] + d * math.cos(yaw), hub[1] + d * math.sin(yaw), -alt])
                q = quat_from_euler(0.0, 0.0, math.atan2(hub[1] - pos[1], hub[0] - pos[0]) + math.radians(dyaw))
                f = r.render(pos, q, 0.0)
                lab = next(x for x in f.labels if x.cls == "wind_turbine")
                gray = cv2.cvtColor(f.rgb, cv2.COLOR_RGB2GRAY)
                t0 = time.perf_counter()
                m = measure_still_rotor(gray, lab.box_xyxy_px)
                ms = (time.perf_counter() - t0) * 1000.0
                uv, _ = pinhole.project_ned(np.vstack([hub, hub + np.array([0.0, 0.0, -t.blade_length_m])]), pos, q,
                                            cam)
                L = float(uv[0][1] - uv[1][1])
                if m is None:
                    print(f"| {phase:.0f} | {d:.0f} | {alt:.0f} | - | - ({L:.2f}) | - | - | none | {ms:.1f} |")
                    rows.append((0, math.nan, math.nan, math.nan, ms))
                    continue
                he = float(np.hypot(*np.subtract(m.hub_uv, lab.turbine["hub_px"])))
                te = m.mercedes_tip_uv[1] - float(uv[1][1])
                le = m.blade_px / L - 1.0
                print(f"| {phase:.0f} | {d:.0f} | {alt:.0f} | {he:.2f} | {m.blade_px:.2f} ({L:.2f}) | {100 * le:+.1f} % "
                      f"| {te:+.2f} | {len(m.tips_uv)} | {ms:.1f} |")
                rows.append((len(m.tips_uv), he, le, te, ms))
    a = np.array(rows)
    print("\n| tips seen | frames | hub error px, max | blade error, max abs | tip row error px, rms / max abs |")
    print("|---|---|---|---|---|")
    for n in (3, 2):
        s = a[a[:, 0] == n]
        if len(s):
            print(f"| {n} | {len(s)} | {s[:, 1].max():.2f} | {100 * np.abs(s[:, 2]).max():.1f} % | "
                  f"{math.sqrt(float(np.mean(s[:, 3] ** 2))):.2f} / {np.abs(s[:, 3]).max():.2f} |")
    print(f"| none | {int(np.sum(a[:, 0] == 0))} of {len(a)} | | | |")
    print(f"time per frame: median {np.median(a[:, 4]):.1f} ms, max {a[:, 4].max():.1f} ms")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
