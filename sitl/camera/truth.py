"""Simulator truth of the SITL camera (pure: dicts and bytes in and out, no I/O); simulation-only.

Truth (key ``uav/{id}/sim/truth``, evaluation only, never for the companion): JSON :func:`truth_message` with
``"schema": "uav.sim_truth/1"``: the vehicle pose at the stamp (the world's NED frame, with the vehicle's home in
it), every target's geometry and truth height, the
frame's labels (boxes, flags, top points, blade phase); ``stamp`` and ``seq`` are those of the image it belongs
to. Schemas: ``configs/schemas/``. The image itself (key, header, encodings) is a wire format shared with the
companion and lives in :mod:`configs.wire.camera`.
"""

from __future__ import annotations

import json
import math

import numpy as np

from configs.camera import CameraConfig
from configs.world import ElectricTower, Turbine, World
from sitl.camera.labels import Label, turbine_state
from sitl.dynamics.rotation import euler_from_quat

TRUTH_SCHEMA = "uav.sim_truth/1"


def truth_key(vehicle_id: str) -> str:
    return f"uav/{vehicle_id}/sim/truth"


def _clean(x):
    """JSON-safe copy: tuples -> lists, numpy -> Python, non-finite floats -> None."""
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    if isinstance(x, (np.floating, float)):
        return float(x) if math.isfinite(float(x)) else None
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    if isinstance(x, np.ndarray):
        return _clean(x.tolist())
    return x


def target_geometry(t: Turbine | ElectricTower) -> dict:
    """A target's class, pose and dimensions, with the truth height computed from them."""
    if isinstance(t, Turbine):
        return {"class": "wind_turbine", "name": t.name, "base_ned_m": list(t.base_ned_m), "height_m": t.height_m,
                "top_ned_m": list(t.top_ned_m), "tower_height_m": t.tower_height_m,
                "tower_base_radius_m": t.tower_base_radius_m, "tower_top_radius_m": t.tower_top_radius_m,
                "hub_height_m": t.hub_height_m, "hub_ned_m": list(t.hub_ned_m), "blade_length_m": t.blade_length_m,
                "nacelle_yaw_deg": t.nacelle_yaw_deg, "rotor_speed_rpm": t.rotor_speed_rpm,
                "rotor_phase_deg": t.rotor_phase_deg}
    return {"class": "electric_tower", "name": t.name, "base_ned_m": list(t.base_ned_m), "height_m": t.height_m,
            "top_ned_m": list(t.top_ned_m), "base_width_m": t.base_width_m, "top_width_m": t.top_width_m,
            "yaw_deg": t.yaw_deg, "cross_arm_heights_m": [a.height_m for a in t.cross_arms]}


def truth_message(world: World, cam: CameraConfig, vehicle_id: str, stamp: float, seq: int, pos_ned_m, q_wxyz,
                  labels: list[Label], home_ned_m=None) -> dict:
    """The truth sample for the frame ``seq`` rendered at ``stamp`` from ``pos_ned_m``, ``q_wxyz`` (the world's
    NED frame). ``home_ned_m``: the vehicle's home in that frame, its own NED origin (:mod:`sitl.spawn`; zero when
    None): what the vehicle's local positions are about."""
    pos = np.asarray(pos_ned_m, float)
    q = np.asarray(q_wxyz, float)
    by_name = {lab.name: lab for lab in labels}
    targets = []
    for i, t in enumerate(world.targets):
        g = target_geometry(t)
        g["id"] = i + 1
        lab = by_name.get(t.name)
        g["visible"] = lab is not None
        g["label"] = lab.to_dict() if lab is not None else None
        if isinstance(t, Turbine):
            g["rotor"] = lab.turbine if lab is not None else turbine_state(t, stamp, pos, q, cam)
        targets.append(g)
    msg = {
        "schema": TRUTH_SCHEMA, "vehicle_id": vehicle_id, "world": world.name, "stamp": float(stamp), "seq": int(seq),
        "vehicle": {"pos_ned_m": pos.tolist(), "q_wxyz": q.tolist(), "euler_rad": euler_from_quat(q).tolist(),
                    "home_ned_m": [0.0, 0.0, 0.0] if home_ned_m is None else np.asarray(home_ned_m, float).tolist()},
        "camera": {"width": cam.width, "height": cam.height, "fx": cam.fx, "fy": cam.fy, "cx": cam.cx, "cy": cam.cy},
        "targets": targets,
        "labels": [lab.to_dict() for lab in labels],
    }
    return _clean(msg)


def dumps(msg: dict) -> bytes:
    return json.dumps(msg, separators=(",", ":"), allow_nan=False).encode()
