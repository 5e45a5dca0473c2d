"""PNG plots of one flight from its record alone (``python -m companion report DIR``).

- ``climb_row_error.png``: image-row error ``v_top - cy`` (px) of the target's top point while climbing.
- ``trajectory_3d.png``: the vehicle's trajectory (north, east, up), the EKF target estimates, the reported
  target as a vertical segment from the ground to its measured height, and the truth when given.
- ``ekf_vs_depth.png``: the EKF's longitudinal distance ``x_c[0]`` against the measured depth (eq. 4), and the
  true distance when given (the paper's Fig. 13).
- ``confidence.png``: the detection confidence of each frame of the hover's calibration (standard) and the one taken
  at the predicted peak (active inference; the paper's Fig. 9).
- ``tip_pixel_error.png``: the wind turbine's upper blade tip, its row error ``y_p - v0`` at each sighting of the
  lambda climb and the servoing, the lambda phase shaded, the ``|e| < 2 px`` band (the paper's Fig. 12).

Matplotlib draws on its Agg canvas through ``Figure`` objects (no pyplot, no display, no global backend switch).
A plot without data is still written, with "no data" in its title.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from companion.io.record import read_record, resolve_record
from configs.wire.companion import name_of

NO_DATA = "no data"


@dataclass
class FlightData:
    """What the plots need, from one record. Times: message ``stamp`` (s since autopilot boot)."""

    climb_row_error: list[tuple[float, float]] = field(default_factory=list)  # (stamp, v_top - cy px)
    trajectory_ned_m: list[tuple[float, float, float]] = field(default_factory=list)
    ekf_pos_ned_m: list[tuple[float, float, float]] = field(default_factory=list)
    ekf_longitudinal_m: list[tuple[float, float]] = field(default_factory=list)  # (stamp, x_c[0] m)
    depth_m: list[tuple[float, float]] = field(default_factory=list)  # (stamp, depth m)
    detect_confidence: list[tuple[float, float]] = field(default_factory=list)  # (stamp, confidence) in ``detect``
    steps: list[tuple[float, str]] = field(default_factory=list)  # (stamp, step) of each ``step_started`` event
    report: dict[str, Any] | None = None  # the last report message

    def turbine(self, key: str) -> dict[str, Any]:
        """One object of the report's ``turbine`` details ({} where there is none)."""
        tb = (self.report or {}).get("turbine")
        got = tb.get(key) if isinstance(tb, dict) else None
        return got if isinstance(got, dict) else {}

    def step_span(self, name: str) -> tuple[float, float] | None:
        """(start, end) stamps of the first time the mission was in step ``name`` (end: the next step's start, or
        the last stamp seen); None if it never was."""
        for i, (t0, step) in enumerate(self.steps):
            if step == name:
                if i + 1 < len(self.steps):
                    return t0, self.steps[i + 1][0]
                ends = [t for t, _ in self.depth_m + self.detect_confidence + self.climb_row_error]
                return t0, max([t0, *ends])
        return None


def _finite(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _vec(x: Any, n: int) -> tuple[float, ...] | None:
    if isinstance(x, list) and len(x) == n and all(_finite(v) for v in x):
        return tuple(float(v) for v in x)
    return None


def collect(record: str | Path) -> FlightData:
    """Read the record (a file or a directory's newest ``.mcap``) into :class:`FlightData`."""
    data = FlightData()
    for _topic, msg, _log_ns in read_record(record):
        try:
            name = name_of(msg.get("schema"))
        except ValueError:
            continue  # frames, calibration, foreign messages
        t = msg.get("stamp")
        if not _finite(t):
            continue
        if name == "track" and msg.get("step") == "climb" and _finite(msg.get("top_row_error_px")):
            data.climb_row_error.append((t, float(msg["top_row_error_px"])))
        elif name == "telemetry":
            p = _vec(msg.get("pos_ned_m"), 3)
            if p is not None:
                data.trajectory_ned_m.append(p)
        elif name == "estimate":
            ekf = msg.get("ekf") if isinstance(msg.get("ekf"), dict) else {}
            p = _vec(ekf.get("pos_ned_m"), 3)
            if p is not None:
                data.ekf_pos_ned_m.append(p)
            xc = _vec(ekf.get("x_c_m"), 3)
            if xc is not None:
                data.ekf_longitudinal_m.append((t, xc[0]))
            if _finite(msg.get("depth_m")):
                data.depth_m.append((t, float(msg["depth_m"])))
        elif name == "detection" and msg.get("step") == "detect":
            c = _target_confidence(msg)
            if c is not None:
                data.detect_confidence.append((t, c))
        elif name == "event" and msg.get("kind") == "step_started" and isinstance(msg.get("step"), str):
            data.steps.append((t, msg["step"]))
        elif name == "report":
            data.report = msg
    return data


def _target_confidence(msg: dict) -> float | None:
    """The chosen detection's confidence; 0 where the frame had none (the standard detection's miss)."""
    dets, i = msg.get("detections"), msg.get("chosen")
    if not isinstance(dets, list):
        return None
    if isinstance(i, int) and not isinstance(i, bool) and 0 <= i < len(dets) and isinstance(dets[i], dict):
        c = dets[i].get("confidence")
        return float(c) if _finite(c) else None
    return 0.0


def make_report(record: str | Path, out_dir: str | Path | None = None, truth: dict | None = None) -> list[Path]:
    """Write the five PNGs of one flight and return their paths.

    ``record``: an ``.mcap`` file or a directory (its newest ``.mcap``); ValueError if it does not exist or is not
    MCAP. ``out_dir``: default the record's directory. ``truth`` (all keys optional):
    ``{"target_base_ned_m": [n, e, d], "target_height_m": h, "longitudinal_m": [[stamp, m], ...], "rotor":
    {"hub_ned_m": [n, e, d], "blade_length_m": r, "axis_yaw_deg": deg}}``.
    """
    path = resolve_record(record)
    out = Path(out_dir) if out_dir is not None else path.parent
    out.mkdir(parents=True, exist_ok=True)
    data = collect(path)
    truth = truth or {}
    paths = [out / "climb_row_error.png", out / "trajectory_3d.png", out / "ekf_vs_depth.png",
             out / "confidence.png", out / "tip_pixel_error.png"]
    plot_climb_row_error(data, paths[0])
    plot_trajectory_3d(data, paths[1], truth)
    plot_ekf_vs_depth(data, paths[2], truth)
    plot_confidence(data, paths[3])
    plot_tip_pixel_error(data, paths[4])
    return paths


def _figure(size: tuple[float, float] = (8.0, 5.0)):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=size, dpi=100)
    FigureCanvasAgg(fig)
    return fig


def _save(fig, path: Path) -> None:
    fig.tight_layout()
    fig.savefig(path, format="png")


def plot_climb_row_error(data: FlightData, path: Path) -> str:
    """Top point's row error against time during the climb; returns the title."""
    fig = _figure()
    ax = fig.add_subplot()
    title = "Top point row error while climbing (v_top - cy)"
    if data.climb_row_error:
        t, e = zip(*data.climb_row_error)
        ax.plot(t, e, ".-", ms=3, lw=1, label="v_top - cy")
        ax.legend(loc="best")
    else:
        title += f": {NO_DATA}"
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xlabel("stamp (s since autopilot boot)")
    ax.set_ylabel("row error (px)")
    ax.grid(True, alpha=0.3)
    ax.set_title(title)
    _save(fig, path)
    return title


def plot_trajectory_3d(data: FlightData, path: Path, truth: dict | None = None) -> str:
    """Trajectory, EKF estimates, reported and true target in north / east / up (m); returns the title."""
    truth = truth or {}
    fig = _figure((8.0, 7.0))
    ax = fig.add_subplot(projection="3d")
    pts: list[tuple[float, float, float]] = []  # (n, e, up) of everything drawn, for equal axis spans

    def neu(p: tuple[float, ...]) -> tuple[float, float, float]:
        return p[0], p[1], -p[2]

    if data.trajectory_ned_m:
        tr = [neu(p) for p in data.trajectory_ned_m]
        n, e, u = zip(*tr)
        ax.plot(n, e, u, color="tab:blue", lw=1.2, label="trajectory")
        ax.scatter([n[0]], [e[0]], [u[0]], color="tab:blue", marker="o", s=20)
        pts += tr
    if data.ekf_pos_ned_m:
        ek = [neu(p) for p in data.ekf_pos_ned_m]
        n, e, u = zip(*ek)
        ax.scatter(n, e, u, color="tab:orange", s=6, alpha=0.6, label="EKF target estimate")
        pts += ek
    rep = data.report or {}
    base = _vec(rep.get("target_ned_m"), 3)
    if base is not None:
        pts += _draw_target(ax, base, rep.get("height_m"), "tab:red", "reported target")
    tbase = _vec(truth.get("target_base_ned_m"), 3)
    if tbase is not None:
        pts += _draw_target(ax, tbase, truth.get("target_height_m"), "tab:green", "true target")
    bf = data.turbine("blade_fit")
    hub, r = _vec(bf.get("hub_ned_m"), 3), bf.get("blade_length_m")
    fin = _vec(rep.get("final_pos_ned_m"), 3) or (data.trajectory_ned_m[-1] if data.trajectory_ned_m else None)
    if hub is not None and _finite(r) and float(r) > 0.0 and fin is not None:
        # the companion sees the rotor face-on: its disc is drawn facing the vehicle's final position
        yaw = math.atan2(fin[1] - hub[1], fin[0] - hub[0])
        pts += _draw_disc(ax, hub, float(r), yaw, "tab:red", "measured rotor disc")
    rot = truth.get("rotor") if isinstance(truth.get("rotor"), dict) else {}
    thub, tr = _vec(rot.get("hub_ned_m"), 3), rot.get("blade_length_m")
    if thub is not None and _finite(tr) and float(tr) > 0.0 and _finite(rot.get("axis_yaw_deg")):
        pts += _draw_disc(ax, thub, float(tr), math.radians(float(rot["axis_yaw_deg"])), "tab:green",
                          "true rotor disc")
    title = "Trajectory and target (north, east, up)"
    if not pts:
        title += f": {NO_DATA}"
    else:
        _equal_spans(ax, pts)
        ax.legend(loc="upper left")
    ax.set_xlabel("north (m)")
    ax.set_ylabel("east (m)")
    ax.set_zlabel("up (m)")
    ax.set_title(title)
    _save(fig, path)
    return title


def _draw_target(ax, base_ned: tuple[float, ...], height: Any, color: str, label: str
                 ) -> list[tuple[float, float, float]]:
    """A vertical segment from the ground point up ``height`` m (a marker when the height is unknown)."""
    n, e, up = base_ned[0], base_ned[1], -base_ned[2]
    if _finite(height):
        top = up + float(height)
        ax.plot([n, n], [e, e], [up, top], color=color, lw=3, label=f"{label} ({float(height):.2f} m)")
        ax.scatter([n], [e], [top], color=color, marker="^", s=30)
        return [(n, e, up), (n, e, top)]
    ax.scatter([n], [e], [up], color=color, marker="x", s=40, label=label)
    return [(n, e, up)]


def _draw_disc(ax, hub_ned: tuple[float, ...], radius_m: float, axis_yaw_rad: float, color: str, label: str
               ) -> list[tuple[float, float, float]]:
    """The circle the blade tips sweep: centre the hub, in the vertical plane whose normal has heading
    ``axis_yaw_rad``; returns its points as (north, east, up)."""
    side = (-math.sin(axis_yaw_rad), math.cos(axis_yaw_rad))  # horizontal, in the disc's plane
    ring = []
    for k in range(73):
        a = 2.0 * math.pi * k / 72
        ring.append((hub_ned[0] + radius_m * math.sin(a) * side[0], hub_ned[1] + radius_m * math.sin(a) * side[1],
                     -hub_ned[2] + radius_m * math.cos(a)))
    n, e, u = zip(*ring)
    ax.plot(n, e, u, color=color, lw=1.2, ls="--", label=f"{label} (r {radius_m:.1f} m)")
    ax.scatter([hub_ned[0]], [hub_ned[1]], [-hub_ned[2]], color=color, marker="o", s=15)
    return ring


def _equal_spans(ax, pts: list[tuple[float, float, float]]) -> None:
    """Same metres per unit on all three axes, so a tower looks like a tower."""
    lo = [min(p[i] for p in pts) for i in range(3)]
    hi = [max(p[i] for p in pts) for i in range(3)]
    half = max(max(h - lo_ for lo_, h in zip(lo, hi)) / 2.0, 1.0)
    mid = [(a + b) / 2.0 for a, b in zip(lo, hi)]
    ax.set_xlim(mid[0] - half, mid[0] + half)
    ax.set_ylim(mid[1] - half, mid[1] + half)
    ax.set_zlim(mid[2] - half, mid[2] + half)


def plot_ekf_vs_depth(data: FlightData, path: Path, truth: dict | None = None) -> str:
    """EKF longitudinal distance and measured depth (m) against time; returns the title."""
    truth = truth or {}
    fig = _figure()
    ax = fig.add_subplot()
    title = "EKF longitudinal distance and measured depth"
    drawn = False
    if data.depth_m:
        t, d = zip(*data.depth_m)
        ax.plot(t, d, ".-", ms=3, lw=0.8, color="tab:gray", label="measured depth (eq. 4)")
        drawn = True
    if data.ekf_longitudinal_m:
        t, x = zip(*data.ekf_longitudinal_m)
        ax.plot(t, x, "-", lw=1.5, color="tab:orange", label="EKF x_c[0]")
        drawn = True
    tl = [(float(r[0]), float(r[1])) for r in (truth.get("longitudinal_m") or [])
          if isinstance(r, (list, tuple)) and len(r) == 2 and _finite(r[0]) and _finite(r[1])]
    if tl:
        t, x = zip(*tl)
        ax.plot(t, x, "--", lw=1.2, color="tab:green", label="true distance")
    if drawn:
        ax.legend(loc="best")
    else:
        title += f": {NO_DATA}"
    ax.set_xlabel("stamp (s since autopilot boot)")
    ax.set_ylabel("longitudinal distance (m)")
    ax.grid(True, alpha=0.3)
    ax.set_title(title)
    _save(fig, path)
    return title


def plot_confidence(data: FlightData, path: Path) -> str:
    """The paper's Fig. 9: detection confidence against time at the hover, each calibration frame (standard) and
    the detection taken at the predicted peak (active); returns the title."""
    fig = _figure()
    ax = fig.add_subplot()
    ai = data.turbine("active_inference")
    title = "Detection confidence at the hover: standard and active"
    if data.detect_confidence:
        t, c = zip(*data.detect_confidence)
        ax.plot(t, c, ".-", ms=3, lw=0.8, color="tab:gray", label="each frame (standard)")
        mean = ai.get("standard_confidence_mean")
        if _finite(mean):
            ax.axhline(float(mean), color="tab:blue", ls="--", lw=1.0, label=f"standard mean {float(mean):.3f}")
        ts, ca = ai.get("active_stamp_s"), ai.get("active_confidence")
        if _finite(ts) and _finite(ca):
            ax.plot([float(ts)], [float(ca)], "*", ms=14, color="tab:red",
                    label=f"active ({ai.get('predictor', '?')}) {float(ca):.3f}")
            if _finite(ai.get("peak_error_s")):
                ax.axvline(float(ts) - float(ai["peak_error_s"]), color="tab:red", lw=0.8, alpha=0.6,
                           label="predicted peak")
        else:
            title += " (no active inference)"
        ax.legend(loc="lower right")
    else:
        title += f": {NO_DATA}"
    ax.set_xlabel("stamp (s since autopilot boot)")
    ax.set_ylabel("confidence")
    ax.grid(True, alpha=0.3)
    ax.set_title(title)
    _save(fig, path)
    return title


def plot_tip_pixel_error(data: FlightData, path: Path, tolerance_px: float = 2.0) -> str:
    """The paper's Fig. 12: the upper blade tip's row error at each sighting of the lambda climb and the servoing
    against time, the lambda phase shaded, the ``|e| < tolerance_px`` band; returns the title."""
    fig = _figure()
    ax = fig.add_subplot()
    title = "Blade tip pixel error y_p - v0 (lambda climb, then servoing)"
    tb = (data.report or {}).get("turbine")
    rows = tb.get("pixel_error") if isinstance(tb, dict) else None
    pe = [(float(r[0]), float(r[1])) for r in (rows if isinstance(rows, list) else [])
          if isinstance(r, (list, tuple)) and len(r) >= 2 and _finite(r[0]) and _finite(r[1])]
    if pe:
        for name, color in (("lambda", "tab:orange"), ("servo", "tab:green"), ("still_climb", "tab:orange"),
                            ("still_servo", "tab:green")):  # a still rotor's climb and servoing
            span = data.step_span(name)
            if span is not None:
                ax.axvspan(*span, color=color, alpha=0.15, label=f"{name} step")
        ax.axhspan(-tolerance_px, tolerance_px, color="tab:gray", alpha=0.2, label=f"|e| < {tolerance_px:g} px")
        t, e = zip(*pe)
        ax.plot(t, e, "o-", ms=4, lw=1.0, color="tab:blue", label="tip row error")
        lam, sv = data.turbine("lambda"), data.turbine("servo")
        if _finite(lam.get("time_s")) and _finite(sv.get("time_s")):
            title += f": lambda {float(lam['time_s']):.1f} s, servo {float(sv['time_s']):.1f} s"
        ax.legend(loc="best")
    else:
        title += f": {NO_DATA}"
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xlabel("stamp (s since autopilot boot)")
    ax.set_ylabel("row error (px, + below the centre row)")
    ax.grid(True, alpha=0.3)
    ax.set_title(title)
    _save(fig, path)
    return title
