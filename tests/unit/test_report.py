"""Flight report PNGs from a synthetic record; no data and bad files."""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from companion.io.record import FlightRecord
from companion.report import NO_DATA, collect, make_report, plot_climb_row_error, plot_ekf_vs_depth, plot_trajectory_3d
from configs.wire import companion as C
from tests.unit.test_wire_companion import example_fields

NAMES = ["climb_row_error.png", "trajectory_3d.png", "ekf_vs_depth.png"]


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
    # truth alone still draws the true target
    assert NO_DATA not in plot_trajectory_3d(data, tmp_path / "d.png",
                                             {"target_base_ned_m": [5.0, 0.0, 0.0], "target_height_m": 20.0})


def test_bad_records_raise_value_error(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="does not exist"):
        make_report(tmp_path / "missing.mcap")
    with pytest.raises(ValueError, match="no .mcap"):
        make_report(tmp_path)
    bad = tmp_path / "flight.mcap"
    bad.write_text("hello")
    with pytest.raises(ValueError, match="not an MCAP file"):
        make_report(bad)
