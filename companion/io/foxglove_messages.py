"""The companion's messages as Foxglove's own message types (``foxglove-sdk``'s ``foxglove.messages``), for the
flight record and the live view: what Foxglove's Image, 3D, Map and Log panels show without any set-up.

Topics (under ``uav/{id}/``) and what feeds them:

- ``camera/image``: ``CompressedImage`` (JPEG), frame ``camera``;
- ``camera/calibration``: ``CameraCalibration`` (pinhole, no distortion: the frames are undistorted);
- ``foxglove/image_annotations``: ``ImageAnnotations`` from ``detection`` (every box, the chosen one thicker, with
  class and confidence) and from ``track`` (the tracked box and the top point of eq. 5), stamped with the frame's
  stamp so that the Image panel draws them on their frame;
- ``foxglove/transforms``: ``FrameTransforms`` from ``telemetry``: ``map`` (ENU, z up, what the 3D panel expects)
  -> ``ned`` (the mission's local NED frame) -> ``base_link`` (body FRD: position and attitude) -> ``camera``
  (Foxglove's optical convention, x right, y down, z forward; the camera is the body, paper Remark 1);
- ``foxglove/location``: ``LocationFix`` (WGS-84, from the autopilot's global position);
- ``foxglove/scene``: ``SceneUpdate`` from ``estimate``: the EKF's target top point as its 2-sigma covariance
  ellipsoid in ``ned``, with the height as text;
- ``foxglove/log``: ``Log`` from ``event`` (MAVLink severities mapped onto Foxglove's levels).

Pure conversion: dicts in (the companion's JSON messages, :func:`configs.wire.companion.message`), Foxglove
message objects out; no I/O. Stamps are the autopilot's clock (s since boot), as everywhere in the companion.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from foxglove import messages as fm

WORLD_FRAME = "map"  # ENU
NED_FRAME = "ned"
BODY_FRAME = "base_link"
CAMERA_FRAME = "camera"

# map (ENU) -> ned: x_enu = y_ned, y_enu = x_ned, z_enu = -z_ned; the rotation taking ENU axes onto NED ones is
# 180 deg about (1, 1, 0)/sqrt(2): quaternion (x, y, z, w) = (1/sqrt2, 1/sqrt2, 0, 0)
_Q_ENU_NED = (math.sqrt(0.5), math.sqrt(0.5), 0.0, 0.0)
# base_link (FRD: x forward, y right, z down) -> camera optical (x right, y down, z forward): the columns of R are
# the optical axes in body axes, x_o = y_b, y_o = z_b, z_o = x_b
_R_BODY_OPTICAL = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])

_LOG_LEVELS = {"emergency": fm.LogLevel.Fatal, "alert": fm.LogLevel.Fatal, "critical": fm.LogLevel.Fatal,
               "error": fm.LogLevel.Error, "warning": fm.LogLevel.Warning, "notice": fm.LogLevel.Info,
               "info": fm.LogLevel.Info, "debug": fm.LogLevel.Debug}
_COLOURS = {"wind_turbine": (0.1, 0.6, 1.0), "electric_tower": (1.0, 0.55, 0.0)}
_TRACK_COLOUR = (0.2, 1.0, 0.2)


@dataclass(frozen=True)
class FoxgloveMessage:
    """One Foxglove message for ``topic`` (``uav/{id}/...``) at ``stamp_s`` (autopilot clock)."""

    topic: str
    message: Any  # a foxglove.messages object: .encode() -> protobuf bytes, .get_schema() -> foxglove.Schema
    stamp_s: float


def timestamp(stamp_s: float) -> fm.Timestamp:
    """Seconds (>= 0) -> a Foxglove Timestamp (sec, nsec)."""
    ns = int(round(float(stamp_s) * 1e9))
    if ns < 0:
        raise ValueError(f"stamp must be >= 0 s, got {stamp_s!r}")
    return fm.Timestamp(ns // 1_000_000_000, ns % 1_000_000_000)


def quat_from_matrix(R: np.ndarray) -> tuple[float, float, float, float]:
    """A rotation matrix -> quaternion (x, y, z, w), w >= 0 (Shepperd's method)."""
    R = np.asarray(R, dtype=float)
    tr = float(np.trace(R))
    if tr > 0:
        s = 2.0 * math.sqrt(tr + 1.0)
        w, x, y, z = s / 4, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s
    else:
        i = int(np.argmax(np.diag(R)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * math.sqrt(max(1.0 + R[i, i] - R[j, j] - R[k, k], 1e-300))
        q = [0.0, 0.0, 0.0]
        q[i] = s / 4
        q[j] = (R[j, i] + R[i, j]) / s
        q[k] = (R[k, i] + R[i, k]) / s
        w = (R[k, j] - R[j, k]) / s
        x, y, z = q
    if w < 0:
        x, y, z, w = -x, -y, -z, -w
    n = math.sqrt(x * x + y * y + z * z + w * w)
    return x / n, y / n, z / n, w / n


def _quat(q_xyzw) -> fm.Quaternion:
    x, y, z, w = q_xyzw
    return fm.Quaternion(x=float(x), y=float(y), z=float(z), w=float(w))


def _colour(rgb, a: float = 1.0) -> fm.Color:
    return fm.Color(r=rgb[0], g=rgb[1], b=rgb[2], a=a)


def _box(u: float, v: float, w: float, h: float, rgb, thickness: float, ts: fm.Timestamp) -> fm.PointsAnnotation:
    """A centre/size box (px) as a closed outline."""
    x0, y0, x1, y1 = u - w / 2, v - h / 2, u + w / 2, v + h / 2
    pts = [fm.Point2(x=x0, y=y0), fm.Point2(x=x1, y=y0), fm.Point2(x=x1, y=y1), fm.Point2(x=x0, y=y1)]
    return fm.PointsAnnotation(timestamp=ts, type=fm.PointsAnnotationType.LineLoop, points=pts,
                               outline_color=_colour(rgb), thickness=thickness)


def image(jpeg: bytes, stamp_s: float) -> fm.CompressedImage:
    """A JPEG frame in the ``camera`` frame."""
    return fm.CompressedImage(timestamp=timestamp(stamp_s), frame_id=CAMERA_FRAME, data=bytes(jpeg), format="jpeg")


def calibration(width: int, height: int, fx: float, fy: float, cx: float, cy: float, stamp_s: float) -> fm.CameraCalibration:
    """The pinhole intrinsics (px) of undistorted frames."""
    fx, fy, cx, cy = float(fx), float(fy), float(cx), float(cy)
    return fm.CameraCalibration(timestamp=timestamp(stamp_s), frame_id=CAMERA_FRAME, width=int(width),
                                height=int(height), distortion_model="plumb_bob", D=[0.0] * 5,
                                K=[fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0],
                                R=[1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
                                P=[fx, 0.0, cx, 0.0, 0.0, fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0])


def location(lat_deg: float, lon_deg: float, alt_amsl_m: float, stamp_s: float) -> fm.LocationFix | None:
    """The vehicle on the globe (WGS-84 degrees, metres above mean sea level); None when unknown or off the globe."""
    if not (math.isfinite(lat_deg) and math.isfinite(lon_deg) and abs(lat_deg) <= 90 and abs(lon_deg) <= 180):
        return None
    return fm.LocationFix(timestamp=timestamp(stamp_s), frame_id=BODY_FRAME, latitude=float(lat_deg),
                          longitude=float(lon_deg), altitude=float(alt_amsl_m) if math.isfinite(alt_amsl_m) else 0.0,
                          position_covariance_type=fm.LocationFixPositionCovarianceType.Unknown)


def covariance_ellipsoid(cov: np.ndarray, sigmas: float = 2.0) -> tuple[np.ndarray, tuple[float, float, float, float]]:
    """A 3x3 covariance (m^2) -> the ellipsoid's full axis lengths (m, ``2 * sigmas * sqrt(eigenvalue)``) and its
    orientation (quaternion x, y, z, w of the eigenvector basis, right-handed)."""
    cov = 0.5 * (np.asarray(cov, dtype=float) + np.asarray(cov, dtype=float).T)
    vals, vecs = np.linalg.eigh(cov)
    if np.linalg.det(vecs) < 0:
        vecs[:, 2] = -vecs[:, 2]
    return 2.0 * sigmas * np.sqrt(np.clip(vals, 0.0, None)), quat_from_matrix(vecs)


def from_message(msg: dict[str, Any]) -> list[FoxgloveMessage]:
    """The Foxglove messages made from one companion message (none for kinds Foxglove has no panel for)."""
    sid = msg.get("schema", "")
    vid = msg.get("vehicle_id", "uav1")
    kind = sid.removeprefix("uav.companion_").split("/", 1)[0]
    fn = _CONVERTERS.get(kind)
    return [] if fn is None else fn(msg, f"uav/{vid}/foxglove")


def _from_telemetry(msg: dict[str, Any], base: str) -> list[FoxgloveMessage]:
    pos, q = msg.get("pos_ned_m"), msg.get("q_wxyz")
    if pos is None or q is None or any(x is None for x in pos) or any(x is None for x in q):
        return []
    ts = timestamp(msg["stamp"])
    w, x, y, z = (float(c) for c in q)
    tfs = [
        fm.FrameTransform(timestamp=ts, parent_frame_id=WORLD_FRAME, child_frame_id=NED_FRAME,
                          translation=fm.Vector3(), rotation=_quat(_Q_ENU_NED)),
        fm.FrameTransform(timestamp=ts, parent_frame_id=NED_FRAME, child_frame_id=BODY_FRAME,
                          translation=fm.Vector3(x=float(pos[0]), y=float(pos[1]), z=float(pos[2])),
                          rotation=fm.Quaternion(x=x, y=y, z=z, w=w)),
        fm.FrameTransform(timestamp=ts, parent_frame_id=BODY_FRAME, child_frame_id=CAMERA_FRAME,
                          translation=fm.Vector3(), rotation=_quat(quat_from_matrix(_R_BODY_OPTICAL))),
    ]
    return [FoxgloveMessage(f"{base}/transforms", fm.FrameTransforms(transforms=tfs), float(msg["stamp"]))]


def _from_detection(msg: dict[str, Any], base: str) -> list[FoxgloveMessage]:
    t = float(msg["frame_stamp"])
    ts = timestamp(t)
    points, texts = [], []
    for i, d in enumerate(msg.get("detections") or []):
        rgb = _COLOURS.get(d.get("name"), (1.0, 1.0, 1.0))
        points.append(_box(d["u"], d["v"], d["w"], d["h"], rgb, 4.0 if i == msg.get("chosen") else 1.5, ts))
        texts.append(fm.TextAnnotation(timestamp=ts, position=fm.Point2(x=d["u"] - d["w"] / 2, y=d["v"] - d["h"] / 2 - 4),
                                       text=f"{d.get('name')} {d['confidence']:.2f}", font_size=12.0,
                                       text_color=_colour(rgb), background_color=_colour((0, 0, 0), 0.5)))
    return [FoxgloveMessage(f"{base}/image_annotations", fm.ImageAnnotations(points=points, texts=texts), t)]


def _from_track(msg: dict[str, Any], base: str) -> list[FoxgloveMessage]:
    t = float(msg["frame_stamp"])
    ts = timestamp(t)
    points, circles = [], []
    box = msg.get("box")
    if box is not None and None not in box:
        points.append(_box(*box, _TRACK_COLOUR, 2.0, ts))
    top = msg.get("top_uv")
    if top is not None and None not in top:
        circles.append(fm.CircleAnnotation(timestamp=ts, position=fm.Point2(x=float(top[0]), y=float(top[1])),
                                           diameter=10.0, thickness=2.0, outline_color=_colour(_TRACK_COLOUR),
                                           fill_color=_colour(_TRACK_COLOUR, 0.3)))
    if not points and not circles:
        return []
    return [FoxgloveMessage(f"{base}/image_annotations", fm.ImageAnnotations(points=points, circles=circles), t)]


def _from_estimate(msg: dict[str, Any], base: str) -> list[FoxgloveMessage]:
    ekf = msg.get("ekf") or {}
    pos, cov = ekf.get("pos_ned_m"), ekf.get("cov_ned_m2")
    if not ekf.get("initialised") or pos is None or cov is None or None in pos:
        return []
    cov = np.array(cov, dtype=float)
    if cov.shape != (3, 3) or not np.all(np.isfinite(cov)):
        return []
    size, q = covariance_ellipsoid(cov)
    centre = fm.Vector3(x=float(pos[0]), y=float(pos[1]), z=float(pos[2]))
    name = msg.get("target_class", "target")
    h = msg.get("height_m")
    label = f"{name} top" + (f", height {h:.2f} m" if isinstance(h, (int, float)) else "")
    entity = fm.SceneEntity(
        timestamp=timestamp(msg["stamp"]), frame_id=NED_FRAME, id=f"{name}_top",
        spheres=[fm.SpherePrimitive(pose=fm.Pose(position=centre, orientation=_quat(q)),
                                    size=fm.Vector3(x=float(size[0]), y=float(size[1]), z=float(size[2])),
                                    color=_colour(_COLOURS.get(name, (1.0, 1.0, 1.0)), 0.5))],
        texts=[fm.TextPrimitive(pose=fm.Pose(position=centre, orientation=fm.Quaternion(w=1.0)), billboard=True,
                                font_size=14.0, scale_invariant=True, color=_colour((1.0, 1.0, 1.0)), text=label)])
    return [FoxgloveMessage(f"{base}/scene", fm.SceneUpdate(entities=[entity]), float(msg["stamp"]))]


def _from_event(msg: dict[str, Any], base: str) -> list[FoxgloveMessage]:
    text = f"{msg.get('step', '')} {msg['kind']}: {msg.get('detail', '')}".strip()
    if msg.get("fault"):
        text += f" (fault: {msg['fault']})"
    log = fm.Log(timestamp=timestamp(msg["stamp"]), level=_LOG_LEVELS.get(msg.get("severity"), fm.LogLevel.Info),
                 message=text, name="companion")
    return [FoxgloveMessage(f"{base}/log", log, float(msg["stamp"]))]


_CONVERTERS = {"telemetry": _from_telemetry, "detection": _from_detection, "track": _from_track,
               "estimate": _from_estimate, "event": _from_event}
