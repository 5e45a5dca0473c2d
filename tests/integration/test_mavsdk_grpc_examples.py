"""MAVSDK-Python's own example flows, through the ``mavsdk-grpc`` client and the ``mavsdk_server`` it ships,
against ``python -m sitl run`` (PX4 personality): firmware version, parameters (an unknown one answered at once),
takeoff and land, ``goto_location`` with a yaw, and the sequences of ``offboard_position_ned.py`` and
``offboard_velocity_body.py``, the mission and geofence upload / download / clear, ``do_orbit.py``, virtual
sticks (``manual_control``), ``log_files`` with no logs and ``follow_me``. The vehicle's pose is
scored on the SITL's telemetry as MAVSDK reports it (the orbit and the sticks on the simulator's truth as well:
tests/unit/test_orbit.py, tests/unit/test_sticks.py).

Everything is bounded: each await has a wall-clock timeout (MAVSDK's API gives no autopilot clock), at least
twice what the step takes with the SITL at ``--speedup 2`` and so enough for a SITL a busy machine slows to real
time.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import math
import socket
import time
from collections.abc import AsyncIterator

import pytest

from mavsdk_grpc import System
from mavsdk_grpc.action import ActionError, OrbitYawBehavior
from mavsdk_grpc.follow_me import Config as FollowConfig
from mavsdk_grpc.follow_me import TargetLocation
from mavsdk_grpc.geofence import FenceType, GeofenceData, Point, Polygon
from mavsdk_grpc.log_files import LogFilesError, LogFilesResult
from mavsdk_grpc.mission import MissionItem, MissionPlan
from mavsdk_grpc.offboard import PositionNedYaw, VelocityBodyYawspeed
from mavsdk_grpc.param import ParamError
from mavsdk_grpc.telemetry import FlightMode

pytestmark = [pytest.mark.integration, pytest.mark.timeout(420)]
SPEEDUP = 2.0


def free_tcp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def sitl(module_sitl_factory):
    return module_sitl_factory("--param", "MIS_TAKEOFF_ALT=5", speedup=SPEEDUP)


async def first(aiter, pred, timeout_s: float, what: str):
    """The first item of a MAVSDK telemetry stream that satisfies ``pred`` (wall-clock bound)."""
    async def scan():
        async for item in aiter:
            if pred(item):
                return item
    try:
        return await asyncio.wait_for(scan(), timeout_s)
    except asyncio.TimeoutError:
        raise AssertionError(f"timed out after {timeout_s} s waiting for {what}") from None


@contextlib.asynccontextmanager
async def connect(port: int) -> AsyncIterator[System]:
    """A ``System`` with its own ``mavsdk_server`` on a free gRPC port, connected and with a position.

    The server is stopped on the way out: ``System`` only stops it when garbage-collected, and a server left
    running keeps the client's (non-daemon) log thread alive, so pytest never exits."""
    drone = System(port=free_tcp_port())
    try:
        await drone.connect(system_address=f"udpin://127.0.0.1:{port}")
        await first(drone.core.connection_state(), lambda s: s.is_connected, 30.0, "connection")
        await first(drone.telemetry.health(), lambda h: h.is_global_position_ok and h.is_home_position_ok, 60.0,
                    "global position and home")
        yield drone
    finally:
        drone._stop_mavsdk_server()  # no public close in mavsdk-grpc


async def ned(drone: System) -> tuple[float, float, float]:
    pv = await first(drone.telemetry.position_velocity_ned(), lambda _: True, 5.0, "position")
    return pv.position.north_m, pv.position.east_m, pv.position.down_m


async def yaw_deg(drone: System) -> float:
    return (await first(drone.telemetry.attitude_euler(), lambda _: True, 5.0, "attitude")).yaw_deg


async def land_and_disarm(drone: System) -> None:
    await drone.action.land()
    await first(drone.telemetry.armed(), lambda a: not a, 90.0, "disarm after landing")


async def takeoff(drone: System) -> None:
    await drone.action.arm()
    await drone.action.takeoff()
    await first(drone.telemetry.position(), lambda p: p.relative_altitude_m > 4.7, 40.0, "takeoff to 5 m")


async def flown(port: int, flow) -> None:
    async with connect(port) as drone:
        await flow(drone)


def run(coro, timeout_s: float = 300.0):
    return asyncio.run(asyncio.wait_for(coro, timeout_s))


def angle_diff_deg(a: float, b: float) -> float:
    return abs((a - b + 180.0) % 360.0 - 180.0)


def test_firmware_version_and_parameters(sitl):
    async def flow(drone: System):
        v = await drone.info.get_version()  # MAVSDK's info plugin waits for its own AUTOPILOT_VERSION
        assert v.flight_sw_major == 1
        assert await drone.param.get_param_float("MIS_TAKEOFF_ALT") == pytest.approx(5.0)
        await drone.param.set_param_float("MIS_TAKEOFF_ALT", 6.5)
        assert await drone.param.get_param_float("MIS_TAKEOFF_ALT") == pytest.approx(6.5)
        await drone.param.set_param_float("MIS_TAKEOFF_ALT", 5.0)
        for name in ("SYS_FAILURE_EN", "NOT_A_PARAM"):  # parameters this SITL does not have
            t0 = time.monotonic()
            with pytest.raises(ParamError):
                await drone.param.set_param_int(name, 1)
            # answered (PARAM_ERROR), not five retries into a timeout
            assert time.monotonic() - t0 < 2.0, f"{name}: {time.monotonic() - t0:.1f} s"
    run(flown(sitl.port, flow))


def test_takeoff_goto_with_yaw_and_land(sitl):
    async def flow(drone: System):
        await takeoff(drone)
        home = await first(drone.telemetry.home(), lambda _: True, 5.0, "home")
        here = await first(drone.telemetry.position(), lambda _: True, 5.0, "position")
        # 10 m north, facing south: yaw in degrees at the API, radians on the wire as PX4 reads DO_REPOSITION
        lat = here.latitude_deg + 10.0 / 111_200.0
        await drone.action.goto_location(lat, here.longitude_deg, here.absolute_altitude_m, 180.0)

        def arrived(p) -> bool:
            dn = (p.latitude_deg - lat) * 111_200.0
            de = (p.longitude_deg - here.longitude_deg) * 111_200.0 * math.cos(math.radians(lat))
            return math.hypot(dn, de) < 0.5
        await first(drone.telemetry.position(), arrived, 40.0, "goto position")
        await first(drone.telemetry.attitude_euler(), lambda a: angle_diff_deg(a.yaw_deg, 180.0) < 3.0, 20.0,
                    "facing south")
        await asyncio.sleep(2.0)
        assert angle_diff_deg(await yaw_deg(drone), 180.0) < 3.0  # and holds it
        assert home.latitude_deg == pytest.approx(here.latitude_deg, abs=2e-5)
        await land_and_disarm(drone)
    run(flown(sitl.port, flow))


def test_offboard_position_ned_example_then_offboard_landing(sitl):
    """``offboard_position_ned.py``'s square with yaws, then set down by an OFFBOARD setpoint below the ground
    (the landing after which the estimate used to fall through the ground)."""
    async def flow(drone: System):
        await takeoff(drone)
        n0, e0, _ = await ned(drone)
        await drone.offboard.set_position_ned(PositionNedYaw(n0, e0, -5.0, 0.0))
        await drone.offboard.start()
        for dn, de, d, yaw in ((0, 0, -5, 90), (5, 0, -5, 90), (5, 10, -5, 90), (0, 10, -5, 180), (0, 0, -5, 0)):
            await drone.offboard.set_position_ned(PositionNedYaw(n0 + dn, e0 + de, d, yaw))

            async def there() -> bool:
                n, e, dd = await ned(drone)
                return math.dist((n, e, dd), (n0 + dn, e0 + de, d)) < 0.3 and angle_diff_deg(await yaw_deg(drone),
                                                                                             yaw) < 3.0
            t0 = time.monotonic()
            while not await there():
                assert time.monotonic() - t0 < 30.0, f"corner {(dn, de, d, yaw)} not reached"
                await asyncio.sleep(0.1)
        await drone.offboard.set_position_ned(PositionNedYaw(n0, e0, 0.5, 0.0))  # below the ground
        await first(drone.telemetry.armed(), lambda a: not a, 60.0, "auto-disarm after the offboard landing")
        t0 = time.monotonic()
        while time.monotonic() - t0 < 10.0:  # reported pose stays on the ground (the SITL's truth: tests/unit)
            _, _, d = await ned(drone)
            a = await first(drone.telemetry.attitude_euler(), lambda _: True, 5.0, "attitude")
            assert abs(d) < 0.3 and abs(a.roll_deg) < 1.5 and abs(a.pitch_deg) < 1.5, (d, a)
            await asyncio.sleep(0.5)
        try:
            await drone.offboard.stop()
        except Exception:  # disarmed: PX4 may refuse the mode change; nothing to stop on the ground
            pass
    run(flown(sitl.port, flow))


def test_offboard_velocity_body_example_holds_altitude(sitl):
    async def flow(drone: System):
        await takeoff(drone)
        await drone.offboard.set_velocity_body(VelocityBodyYawspeed(0.0, 0.0, 0.0, 0.0))
        await drone.offboard.start()
        _, _, d0 = await ned(drone)
        for args, dur in (((0, 0, 0, 60), 5), ((0, 0, 0, -60), 5), ((5, 0, 0, 30), 15), ((0, -5, 0, 30), 15),
                          ((0, 0, 0, 0), 3)):
            await drone.offboard.set_velocity_body(VelocityBodyYawspeed(*args))
            await asyncio.sleep(dur / SPEEDUP)
        _, _, d1 = await ned(drone)
        # No altitude hold under a velocity setpoint (PX4 has none either): the altitude drifts by the estimator's
        # vertical-velocity error over the 43 s flown, measured up to 0.41 m (the accelerometer's z bias is learnt with
        # a 10 s time constant). 0.6 m leaves margin; without the bias estimate the drift is 1.6 m a minute (1.1 m).
        assert abs(d1 - d0) < 0.6, f"altitude changed {d0 - d1:+.2f} m under zero climb"
        await drone.offboard.stop()
        await land_and_disarm(drone)
    run(flown(sitl.port, flow))


def test_actions_refused_with_a_reason_not_a_hang(sitl):
    async def flow(drone: System):
        with pytest.raises(ActionError):
            await drone.action.takeoff()  # disarmed: refused at once
    run(flown(sitl.port, flow), 60.0)


def mission_item(lat: float, lon: float, alt_m: float, speed_m_s: float = float("nan")) -> MissionItem:
    """A plain waypoint as MAVSDK's ``mission.py`` example builds it (no gimbal, camera or vehicle action)."""
    nan = float("nan")
    return MissionItem(lat, lon, alt_m, speed_m_s, False, nan, nan, MissionItem.CameraAction.NONE, nan, nan, 1.0,
                       nan, nan, MissionItem.VehicleAction.NONE)


def test_mission_and_geofence_upload_download_clear(sitl):
    """``upload_mission`` / ``download_mission`` / ``clear_mission`` and ``upload_geofence`` answered (they timed
    out while the SITL had no mission storage); what comes back is what went up."""
    async def flow(drone: System):
        here = await first(drone.telemetry.position(), lambda _: True, 5.0, "position")
        lat0, lon0 = here.latitude_deg, here.longitude_deg
        items = [mission_item(lat0 + 1e-4, lon0, 10.0), mission_item(lat0 + 1e-4, lon0 + 1.5e-4, 12.0, 3.0),
                 mission_item(lat0, lon0 + 1.5e-4, 8.0)]
        t0 = time.monotonic()
        await asyncio.wait_for(drone.mission.upload_mission(MissionPlan(items)), 15.0)
        up_s = time.monotonic() - t0
        plan = await asyncio.wait_for(drone.mission.download_mission(), 15.0)
        assert len(plan.mission_items) == 3
        for sent, back in zip(items, plan.mission_items):
            assert back.latitude_deg == pytest.approx(sent.latitude_deg, abs=1e-7)
            assert back.longitude_deg == pytest.approx(sent.longitude_deg, abs=1e-7)
            assert back.relative_altitude_m == pytest.approx(sent.relative_altitude_m, abs=1e-3)
            assert back.acceptance_radius_m == pytest.approx(1.0)
        assert plan.mission_items[1].speed_m_s == pytest.approx(3.0)
        await asyncio.wait_for(drone.mission.clear_mission(), 10.0)
        assert (await asyncio.wait_for(drone.mission.download_mission(), 15.0)).mission_items == []
        square = [Point(lat0 + dn, lon0 + de) for dn, de in ((-3e-4, -4e-4), (3e-4, -4e-4), (3e-4, 4e-4),
                                                             (-3e-4, 4e-4))]
        t0 = time.monotonic()
        await asyncio.wait_for(drone.geofence.upload_geofence(GeofenceData([Polygon(square, FenceType.INCLUSION)],
                                                                           [])), 15.0)
        fence_s = time.monotonic() - t0
        # one round trip per item, no retries: well under MAVSDK's own per-item timeout
        assert up_s < 3.0 and fence_s < 3.0, (up_s, fence_s)
    run(flown(sitl.port, flow), 120.0)


def test_mission_flies_three_waypoints_within_their_acceptance_radius(sitl):
    """``mission.py``'s flow: upload three waypoints, arm, ``start_mission``; PX4 inserts the takeoff, each
    waypoint is reached within its acceptance radius (1 m) on the SITL's reported position, in order, and
    ``mission_progress`` ends at 3 of 3; then land."""
    async def flow(drone: System):
        here = await first(drone.telemetry.position(), lambda _: True, 5.0, "position")
        lat0, lon0 = here.latitude_deg, here.longitude_deg
        m_lat, m_lon = 1.0 / 111_200.0, 1.0 / (111_200.0 * math.cos(math.radians(lat0)))
        wps = [(lat0 + 12 * m_lat, lon0, 6.0), (lat0 + 12 * m_lat, lon0 + 12 * m_lon, 8.0),
               (lat0, lon0 + 12 * m_lon, 6.0)]
        await asyncio.wait_for(drone.mission.upload_mission(MissionPlan([mission_item(*w) for w in wps])), 15.0)
        closest = [math.inf] * 3  # horizontal distance (m) at which each was passed, within 0.8 m vertically

        async def watch() -> None:
            async for p in drone.telemetry.position():
                for i, (lat, lon, alt) in enumerate(wps):
                    d = math.hypot((p.latitude_deg - lat) / m_lat, (p.longitude_deg - lon) / m_lon)
                    if abs(p.relative_altitude_m - alt) <= 0.8:
                        closest[i] = min(closest[i], d)
        watcher = asyncio.ensure_future(watch())
        try:
            await drone.action.arm()
            await drone.mission.start_mission()
            seen: list[int] = []

            def done(pr) -> bool:
                if not seen or seen[-1] != pr.current:
                    seen.append(pr.current)
                return pr.total == 3 and pr.current == 3
            await first(drone.mission.mission_progress(), done, 120.0, "mission progress 3 of 3")
            assert await drone.mission.is_mission_finished()
        finally:
            watcher.cancel()
        print(f"mission progress {seen}; closest approach per waypoint (m): {[round(d, 3) for d in closest]}")
        assert seen == sorted(seen), seen  # items completed in order
        assert all(d <= 1.0 for d in closest), closest
        await land_and_disarm(drone)
    run(flown(sitl.port, flow), 240.0)


def test_geofence_polygon_breach_holds_then_returns(sitl):
    """An inclusion polygon shaped as a U opening north (its notch, north 8..40 m and east -10..10 m of home, is
    outside) uploaded with ``upload_geofence``; ``goto_location`` into the notch is refused (GF_ACTION 2, PX4's
    navigator ignores it), one into the right arm is taken and its straight path crosses the notch: with
    GF_ACTION 2 the vehicle stops there in HOLD a bounded distance past the fence, flies back in by a goto of its
    own without being turned round, and with GF_ACTION 3 the same crossing switches to RETURN_TO_LAUNCH. Each
    breach is said in a STATUSTEXT."""
    async def flow(drone: System):
        here = await first(drone.telemetry.position(), lambda _: True, 5.0, "position")
        lat0, lon0, alt = here.latitude_deg, here.longitude_deg, here.absolute_altitude_m + 5.0
        m_lat, m_lon = 1.0 / 111_200.0, 1.0 / (111_200.0 * math.cos(math.radians(lat0)))
        u_ne = [(-10, -25), (40, -25), (40, -10), (8, -10), (8, 10), (40, 10), (40, 25), (-10, 25)]
        fence = GeofenceData([Polygon([Point(lat0 + n * m_lat, lon0 + e * m_lon) for n, e in u_ne],
                                      FenceType.INCLUSION)], [])
        texts: list[str] = []

        async def listen() -> None:
            async for st in drone.telemetry.status_text():
                texts.append(st.text)
        listener = asyncio.ensure_future(listen())
        try:
            await drone.param.set_param_int("GF_ACTION", 2)
            await asyncio.wait_for(drone.geofence.upload_geofence(fence), 15.0)
            await takeoff(drone)
            n0, e0, _ = await ned(drone)  # the local origin is the boot home, not where this flight starts
            with pytest.raises(ActionError):
                await drone.action.goto_location(lat0 + 20 * m_lat, lon0, alt, float("nan"))  # in the notch

            async def said(n: int, timeout_s: float) -> None:
                """Wait for the n-th "geofence violated" STATUSTEXT (wall-clock bound)."""
                t0 = time.monotonic()
                while sum("geofence violated" in t.lower() for t in texts) < n:
                    assert time.monotonic() - t0 < timeout_s, f"no geofence STATUSTEXT #{n}: {texts}"
                    await asyncio.sleep(0.05)
            # already in HOLD (AUTO.LOITER, where a reposition flies): the breach shows as the text and the stop
            await drone.action.goto_location(lat0 + 35 * m_lat, lon0 + 17 * m_lon, alt, float("nan"))
            await said(1, 20.0)
            past = 0.0  # how far north of the notch's southern edge (north 8 m) the vehicle came

            def stopped(pv) -> bool:
                nonlocal past
                past = max(past, pv.position.north_m - n0 - 8.0)
                return math.hypot(pv.velocity.north_m_s, pv.velocity.east_m_s) < 0.2
            await first(drone.telemetry.position_velocity_ned(), stopped, 20.0, "stopped after the breach")
            n, e, _ = await ned(drone)
            n, e = n - n0, e - e0
            print(f"GF_ACTION 2: stopped {past:.2f} m past the fence at north {n:.2f} m, east {e:.2f} m")
            assert 0.0 < past < 8.0 and abs(e) < 10.0, (past, n, e)  # in the notch, within 8 m of the fence
            await first(drone.telemetry.flight_mode(), lambda m: m == FlightMode.HOLD, 5.0, "still HOLD")
            await drone.action.goto_location(lat0, lon0, alt, float("nan"))  # back in: not turned round
            await first(drone.telemetry.position_velocity_ned(), lambda pv: pv.position.north_m - n0 < 5.0, 30.0,
                        "back inside")
            assert (await first(drone.telemetry.flight_mode(), lambda _: True, 5.0, "mode")) == FlightMode.HOLD
            await drone.param.set_param_int("GF_ACTION", 3)
            await drone.action.goto_location(lat0 + 35 * m_lat, lon0 + 17 * m_lon, alt, float("nan"))
            await first(drone.telemetry.flight_mode(), lambda m: m == FlightMode.RETURN_TO_LAUNCH, 20.0,
                        "RETURN_TO_LAUNCH at the breach")
            await said(2, 5.0)
            violations = [t for t in texts if "geofence violated" in t.lower()]
            print(f"status texts: {texts}")
            assert len(violations) == 2 and "hold" in violations[0] and "return" in violations[1], texts
            await land_and_disarm(drone)
        finally:
            listener.cancel()
            await asyncio.wait_for(drone.geofence.clear_geofence(), 10.0)
            await drone.param.set_param_int("GF_ACTION", 2)
    run(flown(sitl.port, flow), 240.0)


@contextlib.asynccontextmanager
async def collecting(drone: System, *names: str) -> AsyncIterator[dict[str, list[dict]]]:
    """Raw messages of the given names (MAVSDK's mavlink_direct, fields as JSON) collected while in the block."""
    got: dict[str, list[dict]] = {n: [] for n in names}

    async def listen(name: str) -> None:
        async for m in drone.mavlink_direct.message(name):
            got[name].append(json.loads(m.fields_json))
    tasks = [asyncio.ensure_future(listen(n)) for n in names]
    try:
        yield got
    finally:
        for t in tasks:
            t.cancel()


ORBIT_CUSTOM_MODE = (3 << 16) | (1 << 24)  # PX4: main mode POSCTL, sub mode ORBIT


def test_do_orbit_example_radius_speed_direction_and_mode(sitl):
    """``do_orbit.py``'s flow: take off, ``do_orbit`` 5 m about a point 5 m east at 2 m/s facing the centre
    (clockwise, radius > 0), then the same centre with radius -5 m (counter-clockwise), then Hold. Scored on the
    position MAVSDK reports: after the approach, over most of a lap (300 deg swept), the radius within 0.5 m of
    5 m and the ground speed within 0.3 m/s of 2 m/s (the in-process lap on the simulator's truth, tighter:
    tests/unit/test_orbit.py); the angle swept about the centre grows clockwise, then shrinks; the heartbeat shows
    POSCTL / ORBIT while orbiting and ORBIT_EXECUTION_STATUS carries the signed radius and the centre; Hold ends
    the orbit."""
    async def flow(drone: System):
        await takeoff(drone)
        here = await first(drone.telemetry.position(), lambda _: True, 5.0, "position")
        n0, e0, _ = await ned(drone)
        m_lon = 1.0 / (111_200.0 * math.cos(math.radians(here.latitude_deg)))
        c_lat, c_lon, alt = here.latitude_deg, here.longitude_deg + 5.0 * m_lon, here.absolute_altitude_m
        cn, ce = n0, e0 + 5.0  # the centre in the local frame (the vehicle starts on the circle's west point)
        front = OrbitYawBehavior.HOLD_FRONT_TO_CIRCLE_CENTER

        async def lap(min_swept_deg: float, timeout_s: float) -> tuple[list[float], list[float], float]:
            """Radii and speeds until the angle swept about the centre reaches ``min_swept_deg`` (signed)."""
            radii, speeds, swept, last = [], [], 0.0, None
            t0 = time.monotonic()
            async for pv in drone.telemetry.position_velocity_ned():
                dn, de = pv.position.north_m - cn, pv.position.east_m - ce
                ang = math.degrees(math.atan2(de, dn))
                if last is not None:
                    swept += (ang - last + 180.0) % 360.0 - 180.0
                last = ang
                radii.append(math.hypot(dn, de))
                speeds.append(math.hypot(pv.velocity.north_m_s, pv.velocity.east_m_s))
                if abs(swept) >= abs(min_swept_deg) and swept * min_swept_deg > 0:
                    break
                assert time.monotonic() - t0 < timeout_s, f"swept {swept:.0f} deg in {timeout_s} s"
            return radii, speeds, swept

        async with collecting(drone, "HEARTBEAT", "ORBIT_EXECUTION_STATUS") as got:
            await drone.action.do_orbit(5.0, 2.0, front, c_lat, c_lon, alt)
            await lap(30.0, 20.0)  # the start: from hover to 2 m/s
            radii, speeds, swept = await lap(300.0, 40.0)
            print(f"clockwise: radius {min(radii):.2f}..{max(radii):.2f} m, speed {min(speeds):.2f}.."
                  f"{max(speeds):.2f} m/s over {swept:.0f} deg")
            assert all(abs(r - 5.0) < 0.5 for r in radii), (min(radii), max(radii))
            assert all(abs(v - 2.0) < 0.3 for v in speeds), (min(speeds), max(speeds))
            mode = await first(drone.telemetry.flight_mode(), lambda _: True, 5.0, "flight mode")
            assert mode == FlightMode.POSCTL, mode  # MAVSDK reads PX4's main mode only
            orbit_hb = [h for h in got["HEARTBEAT"] if h.get("custom_mode") == ORBIT_CUSTOM_MODE]
            assert orbit_hb and orbit_hb[-1]["base_mode"] & 128, got["HEARTBEAT"][-3:]
            st = got["ORBIT_EXECUTION_STATUS"][-1]
            assert st["radius"] == pytest.approx(5.0)
            assert st["x"] == pytest.approx(c_lat * 1e7, abs=2) and st["y"] == pytest.approx(c_lon * 1e7, abs=2)
            assert st["z"] == pytest.approx(alt, abs=0.05)
            await drone.action.do_orbit(-5.0, 2.0, front, c_lat, c_lon, alt)  # the other way round
            _, _, swept = await lap(-30.0, 20.0)
            _, _, swept = await lap(-90.0, 20.0)
            print(f"counter-clockwise: {swept:.0f} deg")
            assert got["ORBIT_EXECUTION_STATUS"][-1]["radius"] == pytest.approx(-5.0)
            await drone.action.hold()
            await first(drone.telemetry.flight_mode(), lambda m: m == FlightMode.HOLD, 5.0, "HOLD after the orbit")
            n_status = len(got["ORBIT_EXECUTION_STATUS"])
            await asyncio.sleep(1.5)
            assert len(got["ORBIT_EXECUTION_STATUS"]) <= n_status + 1  # no longer streamed (one may be in flight)
        await land_and_disarm(drone)
    run(flown(sitl.port, flow), 240.0)


def test_manual_control_virtual_sticks_fly_position_control(sitl):
    """``manual_control.py``'s flow with virtual sticks at 20 Hz (z 0.5 centred): take off, POSCTL by
    ``start_position_control``; throttle up climbs, centred holds the altitude; pitch forward flies along the
    heading, centred stops and holds; the sticks stopping (manual control lost) leaves the vehicle holding."""
    async def flow(drone: System):
        await takeoff(drone)
        sticks = [0.0, 0.0, 0.5, 0.0]  # x pitch, y roll, z throttle (0..1), r yaw

        async def feed() -> None:
            while True:
                await drone.manual_control.set_manual_control_input(*sticks)
                await asyncio.sleep(0.05)
        feeder = asyncio.ensure_future(feed())

        async def until(pred, timeout_s: float, what: str) -> None:
            t0 = time.monotonic()
            while not pred(await ned(drone)):
                assert time.monotonic() - t0 < timeout_s, f"timed out after {timeout_s} s waiting for {what}"
                await asyncio.sleep(0.05)

        async def still(seconds: float) -> float:
            """How far the vehicle moves over ``seconds`` of wall time (m)."""
            a = await ned(drone)
            await asyncio.sleep(seconds)
            return math.dist(a, await ned(drone))
        try:
            await asyncio.sleep(0.3)
            await drone.manual_control.start_position_control()
            await first(drone.telemetry.flight_mode(), lambda m: m == FlightMode.POSCTL, 5.0, "POSCTL")
            n0, e0, d0 = await ned(drone)
            sticks[2] = 0.8  # throttle up
            await until(lambda p: p[2] < d0 - 2.0, 15.0, "a 2 m climb")
            sticks[2] = 0.5
            await asyncio.sleep(1.0)
            drift = await still(1.5)
            print(f"altitude hold after the climb: moved {drift:.3f} m in 1.5 s")
            assert drift < 0.3
            n0, e0, _ = await ned(drone)
            heading = math.radians(await yaw_deg(drone))
            sticks[0] = 0.6  # pitch forward
            await until(lambda p: math.hypot(p[0] - n0, p[1] - e0) > 6.0, 20.0, "6 m forward")
            n1, e1, _ = await ned(drone)
            off = math.degrees(abs((math.atan2(e1 - e0, n1 - n0) - heading + math.pi) % (2 * math.pi) - math.pi))
            sticks[0] = 0.0
            await first(drone.telemetry.velocity_ned(), lambda v: math.hypot(v.north_m_s, v.east_m_s) < 0.2, 15.0,
                        "stopped")
            await asyncio.sleep(1.0)  # the position lock settles
            drift = await still(1.5)
            print(f"moved {off:.1f} deg off the heading; position hold after stopping: {drift:.3f} m in 1.5 s")
            assert off < 10.0 and drift < 0.3
        finally:
            feeder.cancel()
        await asyncio.sleep(1.0)  # no sticks (COM_RC_LOSS_T 0.5 s): holds, NAV_RCL_ACT 0
        assert await still(1.0) < 0.3
        await land_and_disarm(drone)
    run(flown(sitl.port, flow), 200.0)


def test_log_files_get_entries_empty_at_once(sitl):
    """``log_files`` ``get_entries``: the SITL keeps no logs and says so at once (LOG_ENTRY, num_logs 0), which
    MAVSDK reports as its NO_LOGFILES result (as against PX4 with an empty log directory), not a timeout."""
    async def flow(drone: System):
        t0 = time.monotonic()
        with pytest.raises(LogFilesError) as err:
            await asyncio.wait_for(drone.log_files.get_entries(), 10.0)
        took = time.monotonic() - t0
        assert err.value._result.result == LogFilesResult.Result.NO_LOGFILES and took < 2.0, (err.value, took)
    run(flown(sitl.port, flow), 60.0)


def test_follow_me_config_and_a_static_target(sitl):
    """``follow_me.py``'s flow: ``set_config`` writes PX4's FLW_TGT_* parameters (typed as PX4 has them:
    FLW_TGT_ALT_M an INT32) and ``get_config`` reads them back; after take-off ``start`` switches to
    AUTO.FOLLOW_TARGET (MAVSDK's FOLLOW_ME) and, with a target 15 m north sent by ``set_target_location``, the
    vehicle settles 6 m from it (FLW_TGT_DST) on its own side at 10 m (FLW_TGT_HT) within 0.5 m; ``stop`` holds."""
    async def flow(drone: System):
        cfg = FollowConfig(10.0, 6.0, 0.2, FollowConfig.FollowAltitudeMode.CONSTANT, 4.0, 180.0)
        await asyncio.wait_for(drone.follow_me.set_config(cfg), 10.0)
        assert await drone.param.get_param_float("FLW_TGT_DST") == pytest.approx(6.0)
        assert await drone.param.get_param_int("FLW_TGT_ALT_M") == 0
        back = await asyncio.wait_for(drone.follow_me.get_config(), 10.0)
        assert back.follow_height_m == pytest.approx(10.0) and back.follow_angle_deg == pytest.approx(180.0)
        await takeoff(drone)
        here = await first(drone.telemetry.position(), lambda _: True, 5.0, "position")
        home = await first(drone.telemetry.home(), lambda _: True, 5.0, "home")
        lat = here.latitude_deg + 15.0 / 111_200.0
        await drone.follow_me.start()  # no target yet: holds
        await first(drone.telemetry.flight_mode(), lambda m: m == FlightMode.FOLLOW_ME, 5.0, "FOLLOW_ME")
        await drone.follow_me.set_target_location(TargetLocation(lat, here.longitude_deg, home.absolute_altitude_m,
                                                                 0.0, 0.0, 0.0))

        def settled(p) -> bool:
            dn = (p.latitude_deg - lat) * 111_200.0
            de = (p.longitude_deg - here.longitude_deg) * 111_200.0 * math.cos(math.radians(lat))
            return abs(math.hypot(dn, de) - 6.0) < 0.5 and dn < 0 and abs(p.relative_altitude_m - 10.0) < 0.5
        await first(drone.telemetry.position(), settled, 30.0, "6 m south of the target at 10 m")
        await drone.follow_me.stop()
        await first(drone.telemetry.flight_mode(), lambda m: m == FlightMode.HOLD, 5.0, "HOLD after stop")
        await land_and_disarm(drone)
    run(flown(sitl.port, flow), 150.0)
