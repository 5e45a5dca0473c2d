"""MAVSDK against the SITL, modelled on PX4's MAVSDK integration tests (connect, health, arm, takeoff, offboard
position square, offboard attitude, land, disarm).

Uses the ``mavsdk`` 4.x native binding (synchronous API: Action, Telemetry, Offboard, Param); it has everything
these tests need, so ``mavsdk-grpc`` is not used. The SITL runs at ``--speedup 2``: MAVSDK's own timeouts
(0.5 s per command, 3 s heartbeat, 20 Hz offboard stream) are wall-clock, and on a loaded 2-core machine the
simulation does not keep up with much more; the tolerances below are the issue's (0.3 m takeoff and acceptance
radius, 10 s per leg, land within 2 m of home).
"""

from __future__ import annotations

import math
import time

import pytest

from mavsdk import ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.plugins.action import Action  # noqa: E402
from mavsdk.plugins.offboard import Attitude, Offboard, PositionNedYaw  # noqa: E402
from mavsdk.plugins.param import Param  # noqa: E402
from mavsdk.plugins.telemetry import FlightMode, LandedState, Telemetry  # noqa: E402

pytestmark = pytest.mark.integration
SPEEDUP = 2.0


class Client:
    def __init__(self, port: int) -> None:
        self.mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
        self.mavsdk.add_any_connection(f"udpin://127.0.0.1:{port}")
        system = self.mavsdk.first_autopilot(timeout_s=30.0)
        assert system is not None, "no autopilot heartbeat within 30 s"
        self.system = system
        self.action = Action(system)
        self.telemetry = Telemetry(system)
        self.offboard = Offboard(system)
        self.param = Param(system)

    def wait(self, what: str, pred, timeout_s: float, period_s: float = 0.05):
        """Poll ``pred`` for ``timeout_s`` of wall time. MAVSDK's API gives no autopilot clock to wait on; each
        timeout is at least twice what its step takes at ``--speedup 2``, so a SITL that a busy machine slows to
        real time still passes."""
        t0 = time.monotonic()
        while time.monotonic() - t0 < timeout_s:
            v = pred()
            if v:
                return v
            time.sleep(period_s)
        raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")

    def ned(self) -> tuple[float, float, float]:
        p = self.telemetry.position_velocity_ned().position
        return p.north_m, p.east_m, p.down_m

    def close(self) -> None:
        for plugin in (self.offboard, self.param, self.telemetry, self.action):
            plugin.destroy()
        self.system.destroy()
        self.mavsdk.destroy()


@pytest.fixture
def vehicle(sitl_factory):
    def make(*params: str) -> Client:
        extra = [a for p in params for a in ("--param", p)]
        s = sitl_factory(*extra, speedup=SPEEDUP)
        c = Client(s.port)
        c.sitl = s
        return c

    made: list[Client] = []

    def factory(*params: str) -> Client:
        c = make(*params)
        made.append(c)
        return c

    yield factory
    for c in made:
        c.close()


def takeoff(c: Client) -> float:
    alt = c.param.get_param_float("MIS_TAKEOFF_ALT")
    c.wait("health_all_ok", c.telemetry.health_all_ok, 30.0)
    c.wait("armable", lambda: c.telemetry.health().is_armable, 10.0)
    c.action.arm()
    c.wait("armed", c.telemetry.armed, 5.0)
    c.action.takeoff()
    c.wait("HOLD after takeoff", lambda: c.telemetry.flight_mode() == FlightMode.HOLD
           and c.telemetry.in_air(), 20.0)
    c.wait(f"altitude {alt} m +- 0.3", lambda: abs(c.telemetry.position().relative_altitude_m - alt) < 0.3, 10.0)
    return alt


def land_and_disarm(c: Client) -> None:
    c.action.land()
    c.wait("LAND mode", lambda: c.telemetry.flight_mode() == FlightMode.LAND, 5.0)
    c.wait("on ground", lambda: c.telemetry.landed_state() == LandedState.ON_GROUND, 30.0)
    c.wait("disarmed (COM_DISARM_LAND)", lambda: not c.telemetry.armed(), 15.0)


def test_takeoff_offboard_square_land(vehicle):
    c = vehicle()
    alt = takeoff(c)
    n0, e0, d0 = c.ned()
    assert abs(-d0 - alt) < 0.3
    side = 5.0
    corners = [(side, 0.0), (side, side), (0.0, side), (0.0, 0.0)]
    c.offboard.set_position_ned(PositionNedYaw(n0, e0, -alt, 0.0))
    c.offboard.start()
    c.wait("OFFBOARD", lambda: c.telemetry.flight_mode() == FlightMode.OFFBOARD, 3.0)
    for n, e in corners:
        target = (n0 + n, e0 + e, -alt)
        c.offboard.set_position_ned(PositionNedYaw(*target, 0.0))
        c.wait(f"corner {target} within 0.3 m", lambda: math.dist(c.ned(), target) < 0.3, 10.0)
    c.offboard.stop()
    c.wait("HOLD after offboard stop", lambda: c.telemetry.flight_mode() == FlightMode.HOLD, 3.0)
    land_and_disarm(c)
    n, e, _ = c.ned()
    assert math.hypot(n, e) < 2.0, f"landed {math.hypot(n, e):.2f} m from home"


def test_offboard_attitude(vehicle):
    c = vehicle("MIS_TAKEOFF_ALT=6")
    alt = takeoff(c)
    assert alt == pytest.approx(6.0)
    hover = c.param.get_param_float("MPC_THR_HOVER")
    c.offboard.set_attitude(Attitude(0.0, 0.0, 0.0, hover))
    c.offboard.start()
    c.wait("OFFBOARD", lambda: c.telemetry.flight_mode() == FlightMode.OFFBOARD, 3.0)
    for roll, pitch in ((10.0, 0.0), (0.0, -10.0), (-10.0, 0.0)):
        thrust = min(1.0, hover / (math.cos(math.radians(roll)) * math.cos(math.radians(pitch))))
        c.offboard.set_attitude(Attitude(roll, pitch, 0.0, thrust))

        def tracking() -> bool:
            a = c.telemetry.attitude_euler()
            return abs(a.roll_deg - roll) < 1.5 and abs(a.pitch_deg - pitch) < 1.5 and abs(a.yaw_deg) < 3.0

        c.wait(f"attitude roll {roll} pitch {pitch}", tracking, 3.0)
        time.sleep(0.5)
        assert tracking(), "attitude not held"
    # brake where we are, then land
    n, e, d = c.ned()
    c.offboard.set_position_ned(PositionNedYaw(n, e, d, 0.0))

    def speed() -> float:
        v = c.telemetry.position_velocity_ned().velocity
        return math.sqrt(v.north_m_s ** 2 + v.east_m_s ** 2 + v.down_m_s ** 2)

    c.wait("braked to under 0.5 m/s", lambda: speed() < 0.5, 10.0)
    c.offboard.stop()
    assert c.telemetry.position().relative_altitude_m > 3.0, "lost too much altitude in the attitude test"
    land_and_disarm(c)
