"""A fleet in one world (configs/worlds/fleet.yaml): two SITL processes (system ids 1 and 2, PX4 and ArduPilot,
their own MAVLink ports, spawned 200 m apart) and two companions (Zenoh keys ``uav1``, ``uav2``), every process a
Zenoh client of one router on loopback (scouting off): ``harness.fleet``, as ``python -m harness.fleet`` runs it.

Each flight is scored as the demo scores one (height error at most 0.3 m, depth error at most 3 %, no contact), and
nothing crosses: every companion message under ``uav/ID/`` names ``ID``, each vehicle measured the tower ahead of
it (31.88 m and 24 m: a crossed camera would have measured the other's), each companion's telemetry put in the
world's frame follows its own vehicle's true position, and the vehicles stayed apart. Real time: the two SITLs
and the two companions share the two cores (measured: both reports in 106 s of simulated time, 124 s wall).
"""

from __future__ import annotations

import pytest

from harness.fleet import FleetOptions, readable_fleet, run_fleet

pytestmark = pytest.mark.flight


def test_two_vehicles_two_companions_through_one_router(tmp_path) -> None:
    out = run_fleet(FleetOptions(log_dir=str(tmp_path / "logs"), timeout_s=400.0))
    print("\n" + readable_fleet(out))
    assert not out["error"], out["error"]
    v1, v2 = out["vehicles"]["uav1"], out["vehicles"]["uav2"]
    for s, height, autopilot in ((v1, 31.88, "px4"), (v2, 24.0, "ardupilot")):
        assert s.get("mission_success"), f"{s.get('reason') or s.get('error')} (logs {out['logs']})"
        assert s["autopilot"] == autopilot
        assert abs(s["height_true_m"] - height) < 1e-9  # its own tower, not the other's
        assert abs(s["height_error_m"]) <= 0.3
        assert abs(s["depth_error_m"]) <= 0.03 * s["depth_true_m"]
        assert s["closest_approach_m"] >= 19.0
        assert s["tracking_error_m"] is not None and s["tracking_error_m"] < 3.0, s["tracking_error_m"]
        assert s["truth_samples"] > 500
        assert s["success"] and s["companion_exit"] == 0
    assert v1["home_ned_m"] == [0.0, 0.0, 0.0]
    assert abs(v2["home_ned_m"][0]) < 1e-6 and abs(v2["home_ned_m"][1] - 200.0) < 1e-6
    keys = out["keys"]
    assert keys["crossed"] == [], keys["crossed"]
    for vid in ("uav1", "uav2"):
        n = keys["counts"]
        assert n.get(f"uav/{vid}/camera/image", 0) > 500 and n.get(f"uav/{vid}/sim/truth", 0) > 500, n
        assert n.get(f"uav/{vid}/companion/report") == 1 and n.get(f"uav/{vid}/companion/telemetry", 0) > 500, n
    assert out["min_separation_m"] is not None and out["min_separation_m"] > 150.0
    assert out["sitl_exit"] == {"uav1": 0, "uav2": 0}
    assert out["success"]
