"""Print the companion's messages from Zenoh, one readable line each (``python -m companion listen``).

Line format: ``<stamp s> <kind>  <the few numbers that matter>``; ``--json`` prints the payloads as they came.
"""

from __future__ import annotations

import json
import math
import queue
import sys
import time
from typing import Any, TextIO

from configs.wire.companion import decode, key_all, name_of


def _num(x: Any, fmt: str = ".1f", unit: str = "") -> str:
    """A number for a line, ``-`` when unknown (None / NaN)."""
    if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
        return "-"
    return f"{x:{fmt}}{unit}"


def _vec(v: Any, fmt: str = ".1f") -> str:
    if not isinstance(v, list):
        return "-"
    return "[" + ", ".join(_num(x, fmt) for x in v) + "]"


def _status(m: dict[str, Any]) -> str:
    health = m.get("health") or {}
    rates = m.get("rates_hz") or {}
    lat = m.get("latency_ms") or {}
    state = str(m.get("state", "?"))
    step = str(m.get("step", ""))
    where = state if not step or step == state else f"{state}/{step}"
    cam = f"cam {_num(rates.get('frames'), '.1f')} Hz" if health.get("camera", True) else "cam LOST"
    parts = [f"{where:<9}", "link ok" if health.get("link") else "link LOST", cam,
             f"dropped {m.get('frames_dropped', '-')}", f"lat {_num(lat.get('frame_to_setpoint_median'), '.0f')} ms",
             "armed" if m.get("armed") else "disarmed", str(m.get("mode", "?"))]
    faults = m.get("faults") or []
    if faults:
        parts.append("faults: " + ", ".join(str(f) for f in faults))
    return " ".join(parts)


def _detection(m: dict[str, Any]) -> str:
    dets = m.get("detections") or []
    chosen = m.get("chosen")
    if not dets:
        return f"none ({_num(m.get('perception_ms'), '.0f')} ms)"
    i = chosen if isinstance(chosen, int) and 0 <= chosen < len(dets) else \
        max(range(len(dets)), key=lambda k: dets[k].get("confidence", 0.0))
    d = dets[i]
    line = (f"{d.get('name', '?')} {_num(d.get('confidence'), '.2f')} at ({_num(d.get('u'), '.0f')}, "
            f"{_num(d.get('v'), '.0f')}) {_num(d.get('w'), '.0f')}x{_num(d.get('h'), '.0f')} px")
    if chosen is None:
        line += " (not chosen)"
    if len(dets) > 1:
        line += f" +{len(dets) - 1} more"
    return line


def _track(m: dict[str, Any]) -> str:
    top = m.get("top_uv")
    top_s = f"top ({_num(top[0], '.0f')}, {_num(top[1], '.0f')})" if isinstance(top, list) and len(top) == 2 else "top -"
    return (f"{m.get('status', '?')} {top_s} row err {_num(m.get('top_row_error_px'), '.1f')} px "
            f"points {m.get('n_points', '-')}")


def _sigma(cov: Any) -> str:
    """Largest 1-sigma of a 3x3 covariance (m), from its diagonal."""
    try:
        return _num(math.sqrt(max(float(cov[i][i]) for i in range(3))), ".1f")
    except (TypeError, ValueError, IndexError):
        return "-"


def _estimate(m: dict[str, Any]) -> str:
    ekf = m.get("ekf") or {}
    line = f"height {_num(m.get('height_m'), '.2f')} m depth {_num(m.get('depth_m'), '.1f')} m"
    if ekf.get("initialised"):
        line += f" ekf {_vec(ekf.get('pos_ned_m'))} +-{_sigma(ekf.get('cov_ned_m2'))} m"
        xc = ekf.get("x_c_m")
        if isinstance(xc, list) and xc:
            line += f" x_c {_num(xc[0], '.1f')} m"
    else:
        line += f" ekf not initialised ({ekf.get('reason', '')})"
    return line


def _setpoint(m: dict[str, Any]) -> str:
    parts = [str(m.get("kind", "?"))]
    for k, label in (("pos_ned_m", "pos"), ("vel_ned_mps", "vel"), ("acc_ned_mps2", "acc"), ("q_wxyz", "q")):
        if m.get(k) is not None:
            parts.append(f"{label} {_vec(m[k], '.3f' if k == 'q_wxyz' else '.2f')}")
    yaw = m.get("yaw_rad")
    if yaw is not None:
        parts.append(f"yaw {_num(math.degrees(yaw) if _num(yaw) != '-' else None, '.1f')} deg")
    if m.get("thrust_norm") is not None:
        parts.append(f"thrust {_num(m['thrust_norm'], '.2f')}")
    return " ".join(parts) + f" ({m.get('step', '')})"


def _event(m: dict[str, Any]) -> str:
    return f"{m.get('severity', '?')} {m.get('step', '')}: {m.get('kind', '?')} {m.get('detail', '')}".rstrip()


def _report(m: dict[str, Any]) -> str:
    times = m.get("times_s") or {}
    t = ", ".join(f"{k} {_num(v, '.1f')} s" for k, v in times.items())
    return (f"{'SUCCESS' if m.get('success') else 'FAILED'} {m.get('target_class', '?')} "
            f"height {_num(m.get('height_m'), '.2f')} m depth {_num(m.get('depth_m'), '.1f')} m "
            f"detections {m.get('detections', '-')} times {t or '-'} ({m.get('reason', '')})")


def _telemetry(m: dict[str, Any]) -> str:
    return (f"pos {_vec(m.get('pos_ned_m'), '.2f')} vel {_vec(m.get('vel_ned_mps'), '.2f')} "
            f"{'armed' if m.get('armed') else 'disarmed'} {m.get('mode', '?')}")


_FORMATS = {"status": ("status", _status), "detection": ("detect", _detection), "track": ("track", _track),
            "estimate": ("estimate", _estimate), "setpoint": ("setpoint", _setpoint), "event": ("event", _event),
            "report": ("report", _report), "telemetry": ("telem", _telemetry)}


def format_line(msg: dict[str, Any]) -> str:
    """One readable line for a companion message; compact JSON for anything else (or a malformed message)."""
    try:
        label, fmt = _FORMATS[name_of(msg.get("schema"))]
        return f"{_num(msg.get('stamp'), '.2f')} {label:<8} {fmt(msg)}"
    except Exception:  # unknown schema or a field of the wrong shape: show it as it is
        return json.dumps(msg, separators=(",", ":"), default=str)


def listen(session: Any, vehicle_id: str, json_out: bool, out: TextIO = sys.stdout,
           duration_s: float | None = None, max_messages: int | None = None, err: TextIO = sys.stderr) -> int:
    """Subscribe to ``uav/{vehicle_id}/companion/**`` on a ``zenoh.Session`` and print each message as a line
    (``json_out``: the payload's JSON) on ``out``; payloads that do not decode are skipped with a warning on
    ``err``. Stops after ``duration_s`` seconds (wall clock) or ``max_messages`` printed lines, or on Ctrl-C;
    returns the number of lines printed."""
    inbox: queue.Queue[tuple[str, bytes]] = queue.Queue()

    def on_sample(sample: Any) -> None:  # Zenoh's thread: hand over, print from the caller's thread
        inbox.put((str(sample.key_expr), sample.payload.to_bytes()))

    printed = 0
    deadline = None if duration_s is None else time.monotonic() + duration_s
    sub = session.declare_subscriber(key_all(vehicle_id), on_sample)
    try:
        while max_messages is None or printed < max_messages:
            timeout = 0.2 if deadline is None else min(0.2, deadline - time.monotonic())
            if timeout <= 0:
                break
            try:
                key, payload = inbox.get(timeout=timeout)
            except queue.Empty:
                continue
            try:
                msg = decode(payload)
            except ValueError as exc:
                print(f"warning: {key}: {exc}", file=err, flush=True)
                continue
            line = payload.decode("utf-8") if json_out else format_line(msg)
            print(line, file=out, flush=True)
            printed += 1
    except KeyboardInterrupt:
        pass
    finally:
        try:
            sub.undeclare()
        except Exception:  # the session may already be closing (Ctrl-C)
            pass
    return printed
