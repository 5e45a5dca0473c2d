"""Flight report PNGs from a synthetic record; no data and bad files."""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from companion.io.record import FlightRecord
from companion.report import (NO_DATA, _draw_disc, collect, make_report, plot_climb_row_error, plot_confidence,
                              plot_ekf_vs_depth, plot_tip_pixel_error, plot_trajectory_3d)
from configs.wire import companion as C
from tests.unit.test_wire_companion import example_fields

NAMES = ["climb_row_error.png", "trajectory_3d.png", "ekf_vs_depth.png", "confidence.png", "tip_pixel_error.png"]


def synthetic_flight(directory: Path) -> Path:
    """Approach a 30 m tower 60 m north, climb to its top, report."""
    with FlightRecord(directory) as rec:
        for i in range(60):
            t = 10.0 + 0.5 * i
            n, up = min(i, 30) * 1.0, 2.0 + max(0, i - 30) * 1.0
            rec.write(C.message("telemetry", "uav1", t, **{**example_fields("telemetry"), "pos_ned_m": [n, 0.0, -up]}))
            step = "approach" if i < 30 else "climb"
            rec.write(C.message("track", "uav1", t, **{**example_fields("track"), "step": step,
                                                      "top_row_error_px": -80.0 * math.exp(-0.2 * max(0, i - 30))}))
            ekf = {**example_fields("estimate")["ekf"], "pos_ned_m": [60.0 + 0.1 * (i % 3), 0.0, -30.0],
                   "x_c_m": [60.0 - n + 0.3, 0.0, 0.0]}
            rec.write(C.message("estimate", "uav1", t, **{**example_fields("estimate"), "step": step,
                                                         "depth_m": 60.0 - n + (1.0 if i % 2 else -1.0), "ekf": ekf}))
        rec.write(C.message("report", "uav1", 40.0, **{**example_fields("report"), "target_ned_m": [60.0, 0.0, 0.0],
                                                       "height_m": 30.4}))
        assert rec.errors == 0, rec.last_error
    return rec.path


def assert_pngs(paths: list[Path], directory: Path) -> None:
    assert [p.name for p in paths] == NAMES and all(p.parent == directory for p in paths)
    for p in paths:
        assert p.stat().st_size > 0 and p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        img = cv2.imread(str(p))
        assert img is not None and img.size > 0


def test_report_from_a_synthetic_record(tmp_path: Path) -> None:
    path = synthetic_flight(tmp_path / "rec")
    truth = {"target_base_ned_m": [60.0, 0.0, 0.0], "target_height_m": 30.0,
             "longitudinal_m": [[10.0 + 0.5 * i, 60.0 - min(i, 30)] for i in range(60)]}
    paths = make_report(path, tmp_path / "out", truth)
    assert_pngs(paths, tmp_path / "out")
    assert_pngs(make_report(tmp_path / "rec"), tmp_path / "rec")  # directory in, PNGs beside the record

    data = collect(path)
    assert len(data.climb_row_error) == 30 and data.climb_row_error[0] == (25.0, -80.0)
    assert len(data.trajectory_ned_m) == 60 and len(data.ekf_pos_ned_m) == 60
    assert len(data.ekf_longitudinal_m) == 60 and len(data.depth_m) == 60
    assert data.report is not None and data.report["height_m"] == 30.4
    for plot in (plot_climb_row_error, plot_trajectory_3d, plot_ekf_vs_depth):
        assert NO_DATA not in plot(data, tmp_path / "x.png")


def test_no_data_still_writes_plots_that_say_so(tmp_path: Path) -> None:
    with FlightRecord(tmp_path) as rec:  # status only: nothing any plot uses
        rec.write(C.message("status", "uav1", 1.0, **example_fields("status")))
        rec.write_frame(cv2.imencode(".jpg", np.zeros((8, 8, 3), np.uint8))[1].tobytes(), 1.0, 0, 8, 8)
    assert_pngs(make_report(rec.path), tmp_path)
    data = collect(rec.path)
    assert NO_DATA in plot_climb_row_error(data, tmp_path / "a.png")
    assert NO_DATA in plot_trajectory_3d(data, tmp_path / "b.png", {"longitudinal_m": [[1.0, 2.0]]})
    assert NO_DATA in plot_ekf_vs_depth(data, tmp_path / "c.png", {"longitudinal_m": [[1.0, 2.0], "bad"]})
    assert NO_DATA in plot_confidence(data, tmp_path / "e.png")
    assert NO_DATA in plot_tip_pixel_error(data, tmp_path / "f.png")
    # truth alone still draws the true target
    assert NO_DATA not in plot_trajectory_3d(data, tmp_path / "d.png",
                                             {"target_base_ned_m": [5.0, 0.0, 0.0], "target_height_m": 20.0})


def synthetic_turbine_flight(directory: Path) -> Path:
    """A turbine flight's record: the hover's calibration frames (a confidence that peaks every 0.476 s), the lambda
    climb and the servoing as step events, the report's turbine details."""
    with FlightRecord(directory) as rec:
        det = example_fields("detection")
        for i in range(70):  # 7 s at 10 Hz; every tenth frame without a turbine
            t = 20.0 + 0.1 * i
            conf = 0.9 + 0.05 * math.cos(2.0 * math.pi * (t - 20.0) / 0.476)
            d = {**det["detections"][0], "confidence": conf, "name": "wind_turbine", "cls": 0}
            rec.write(C.message("detection", "uav1", t, **{**det, "step": "detect", "seq": i, "frame_stamp": t,
                                                           "detections": [d] if i % 10 else [],
                                                           "chosen": 0 if i % 10 else None}))
        rec.write(C.message("detection", "uav1", 19.0, **det))  # another step's frame: not the hover's
        for t, step in ((20.0, "detect"), (50.0, "rotor"), (57.0, "lambda"), (88.0, "servo"), (140.0, "done")):
            rec.write(C.message("event", "uav1", t, **{**example_fields("event"), "kind": "step_started",
                                                       "step": step, "severity": "info", "detail": step}))
        pe = [[57.0 + 4.0 * k, 60.0 - 3.0 * k, 40.0 + k] for k in range(8)] + [[120.0, 6.0, 61.0], [135.0, 1.1, 61.5]]
        turbine = {"active_inference": {"predictor": "clock", "standard_confidence_mean": 0.9,
                                        "active_confidence": 0.949, "active_stamp_s": 27.15, "peak_error_s": 0.01},
                   "blade_fit": {"blade_length_m": 38.0, "hub_height_m": 39.5, "hub_ned_m": [140.0, 0.0, -39.5]},
                   "lambda": {"time_s": 31.0}, "servo": {"time_s": 52.0}, "pixel_error": pe}
        rec.write(C.message("report", "uav1", 150.0, **{**example_fields("report"), "target_class": "wind_turbine",
                                                        "target_ned_m": [140.0, 0.0, 0.0], "height_m": 77.5,
                                                        "final_pos_ned_m": [96.0, 0.0, -70.0], "turbine": turbine}))
        assert rec.errors == 0, rec.last_error
    return rec.path


def test_turbine_figures_from_a_synthetic_record(tmp_path: Path) -> None:
    path = synthetic_turbine_flight(tmp_path / "rec")
    data = collect(path)
    assert len(data.detect_confidence) == 70  # the detect step's frames only
    assert data.detect_confidence[0] == (20.0, 0.0)  # a frame without the turbine: confidence 0 (a miss)
    assert data.detect_confidence[1][1] == pytest.approx(0.9 + 0.05 * math.cos(2.0 * math.pi * 0.1 / 0.476))
    assert data.steps[2] == (57.0, "lambda")
    assert data.step_span("lambda") == (57.0, 88.0) and data.step_span("servo") == (88.0, 140.0)
    assert data.step_span("climb") is None
    assert data.turbine("blade_fit")["blade_length_m"] == 38.0 and data.turbine("missing") == {}
    title = plot_tip_pixel_error(data, tmp_path / "tip.png")
    assert NO_DATA not in title and "lambda 31.0 s, servo 52.0 s" in title
    title = plot_confidence(data, tmp_path / "conf.png")
    assert NO_DATA not in title and "no active inference" not in title
    truth = {"rotor": {"hub_ned_m": [141.0, 0.5, -39.48], "blade_length_m": 38.0, "axis_yaw_deg": 180.0}}
    assert NO_DATA not in plot_trajectory_3d(data, tmp_path / "traj.png", truth)
    assert_pngs(make_report(path, tmp_path / "out", truth), tmp_path / "out")


def test_rotor_disc_is_the_blade_circle_facing_its_axis() -> None:
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    ax = Figure().add_subplot(projection="3d")
    hub, r, yaw = (140.0, 10.0, -40.0), 38.0, math.radians(200.0)
    ring = np.array(_draw_disc(ax, hub, r, yaw, "k", "disc"))
    centre = np.array([hub[0], hub[1], -hub[2]])
    np.testing.assert_allclose(np.linalg.norm(ring - centre, axis=1), r, atol=1e-9)  # on the circle
    axis = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    np.testing.assert_allclose((ring - centre) @ axis, 0.0, atol=1e-9)  # in the plane facing the axis
    assert ring[:, 2].max() == pytest.approx(-hub[2] + r) and ring[:, 2].min() == pytest.approx(-hub[2] - r)


def test_bad_records_raise_value_error(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="does not exist"):
        make_report(tmp_path / "missing.mcap")
    with pytest.raises(ValueError, match="no .mcap"):
        make_report(tmp_path)
    bad = tmp_path / "flight.mcap"
    bad.write_text("hello")
    with pytest.raises(ValueError, match="not an MCAP file"):
        make_report(bad)
