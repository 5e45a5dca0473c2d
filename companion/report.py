"""PNG plots of one flight from its record alone (``python -m companion report DIR``).

- ``climb_row_error.png``: image-row error ``v_top - cy`` (px) of the target's top point while climbing.
- ``trajectory_3d.png``: the vehicle's trajectory (north, east, up), the EKF target estimates, the reported
  target as a vertical segment from the ground to its measured height, and the truth when given.
- ``ekf_vs_depth.png``: the EKF's longitudinal distance ``x_c[0]`` against the measured depth (eq. 4), and the
  true distance when given.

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
    report: dict[str, Any] | None = None  # the last report message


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
        elif name == "report":
            data.report = msg
    return data


def make_report(record: str | Path, out_dir: str | Path | None = None, truth: dict | None = None) -> list[Path]:
    """Write the three PNGs of one flight and return their paths.

    ``record``: an ``.mcap`` file or a directory (its newest ``.mcap``); ValueError if it does not exist or is not
    MCAP. ``out_dir``: default the record's directory. ``truth`` (all keys optional):
    ``{"target_base_ned_m": [n, e, d], "target_height_m": h, "longitudinal_m": [[stamp, m], ...]}``.
    """
    path = resolve_record(record)
    out = Path(out_dir) if out_dir is not None else path.parent
    out.mkdir(parents=True, exist_ok=True)
    data = collect(path)
    truth = truth or {}
    paths = [out / "climb_row_error.png", out / "trajectory_3d.png", out / "ekf_vs_depth.png"]
    plot_climb_row_error(data, paths[0])
    plot_trajectory_3d(data, paths[1], truth)
    plot_ekf_vs_depth(data, paths[2], truth)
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
