"""AUTO.MISSION: flying the stored mission item by item with the navigator's segments (PX4 ``navigator/mission``).

Pure: the commander calls :meth:`MissionFlight.update` every step with the estimate; positions are local NED about
home (m), heights above home ``-z``. Items are read through :class:`MissionItemLike` (the mission store's items:
x/y latitude/longitude in 1e-7 deg, z in m, AMSL or above home by frame, params in the command's units).

- NAV_TAKEOFF: climb to its altitude over the current point (on the ground: a takeoff; in the air: a move).
  On the ground with anything else first, a takeoff to ``max(takeoff altitude, the item's height)`` comes first,
  as PX4 inserts one.
- NAV_WAYPOINT: fly there (yaw param4 deg, NaN: keep the heading), reached within the acceptance radius param2
  (<= 0 or NaN: the rules' radius, PX4 :data:`DEFAULT_ACCEPT_M`) horizontally and :data:`ALT_ACCEPT_M`
  vertically, then hold param1 s.
- NAV_LOITER_TIME: fly there, hold param1 s.
- DO_CHANGE_SPEED: param2 > 0 sets the horizontal speed of the following moves (-1: no change, -2: default).
- NAV_RETURN_TO_LAUNCH: the navigator's return (climb, home, descend, land); NAV_LAND: fly over its point (unset:
  here) at the current height, then land. Both complete on the ground.
- After the last item: hold there (PX4 stays in AUTO.MISSION, loitering), :attr:`finished`.

What differs between the autopilots is a :class:`MissionRules` (PX4's by default). ArduCopter's: item 0 is home and
never flown (flight starts at item 1); the acceptance sphere is ``WPNAV_RADIUS`` (3-D distance); no takeoff is
inserted (on the ground only a NAV_TAKEOFF lifts off); armed on the ground the mission waits for MISSION_START
(:attr:`MissionFlight.released`); a NAV_LAND not followed by a NAV_TAKEOFF ends on the ground with a disarm and is
not reported reached (ArduCopter's ``verify_land``), and a mission finished on the ground disarms
(``exit_mission``): :attr:`MissionFlight.disarm_requested`.

Each completed item is appended to :attr:`reached` (for MISSION_ITEM_REACHED) and :attr:`current_seq` moves on
(MISSION_CURRENT); the caller pops them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from sitl.autopilot.navigator import Navigator, NavPhase
from sitl.autopilot.types import EstimatedState, TrajectorySetpoint
from sitl.geo import NedFrame

NAV_WAYPOINT, NAV_LOITER_TIME, NAV_RETURN_TO_LAUNCH, NAV_LAND, NAV_TAKEOFF = 16, 19, 20, 21, 22
DO_CHANGE_SPEED = 178
#: MAV_FRAME_GLOBAL_RELATIVE_ALT(_INT): z above home; the other global frames are AMSL
RELATIVE_ALT_FRAMES = frozenset({3, 6})
INT32_MAX = 2**31 - 1
DEFAULT_ACCEPT_M = 2.0  # PX4 NAV_ACC_RAD
ALT_ACCEPT_M = 0.8  # PX4 NAV_MC_ALT_RAD


@dataclass(frozen=True)
class MissionRules:
    """How an autopilot flies its mission (defaults: PX4's navigator)."""

    first_item: int = 0  # the first item flown (ArduPilot: 1, item 0 is home)
    accept_radius_m: float = DEFAULT_ACCEPT_M  # waypoint acceptance when param2 is 0 (NAV_ACC_RAD, WPNAV_RADIUS)
    accept_sphere: bool = False  # True: 3-D distance within the radius (ArduCopter); False: horizontal + ALT_ACCEPT_M
    insert_takeoff: bool = True  # a mission started on the ground without a NAV_TAKEOFF gets one (PX4)
    wait_for_start: bool = False  # on the ground the mission waits for :attr:`MissionFlight.released` (ArduCopter)
    disarm_on_land: bool = False  # a final NAV_LAND, or a mission finished on the ground, disarms (ArduCopter)


PX4_RULES = MissionRules()
_DO_ITEMS = frozenset({DO_CHANGE_SPEED})


def first_nav_item(items: "list[MissionItemLike]", start: int) -> "MissionItemLike | None":
    """The first navigation item at or after ``start`` (DO items skipped), or None."""
    for item in items[max(start, 0):]:
        if item.command not in _DO_ITEMS:
            return item
    return None


class MissionItemLike(Protocol):
    seq: int
    frame: int
    command: int
    param1: float
    param2: float
    param4: float
    x: int
    y: int
    z: float


class MissionFlight:
    """The state of one AUTO.MISSION run over ``items``, starting at ``start_seq``."""

    def __init__(self, nav: Navigator, items: list[MissionItemLike], home_lla: tuple[float, float, float],
                 start_seq: int = 0, rules: MissionRules = PX4_RULES, in_air: bool = False) -> None:
        self.nav = nav
        self.items = list(items)
        self.rules = rules
        self.home = NedFrame(*home_lla)
        self.home_alt_m = float(home_lla[2])
        self.current_seq = max(rules.first_item, min(int(start_seq), len(self.items) - 1))
        self.reached: list[int] = []
        self.finished = len(self.items) <= rules.first_item
        #: the mission may lift off (False: armed on the ground, waiting for MISSION_START; set by the caller)
        self.released = in_air or not rules.wait_for_start
        #: the mission has ended on the ground and asks the caller to disarm (ArduCopter)
        self.disarm_requested = False
        self.speed_mps: float | None = None
        self._target: np.ndarray | None = None
        self._accept_m = rules.accept_radius_m
        self._hold_s = 0.0
        self._inside_since: float | None = None
        self._started = False  # the current item's segment has been started
        self._takeoff_state = "none"  # the takeoff PX4 inserts: "none", "started", "done"

    # --- geometry ---------------------------------------------------------------------------------------------
    def target_ned(self, item: MissionItemLike, est: EstimatedState) -> np.ndarray:
        """The item's point in local NED; an unset lat/lon (0/0 or INT32_MAX) or altitude: where the vehicle is."""
        p = np.asarray(est.pos_ned_m, float)
        unset_xy = (item.x == 0 and item.y == 0) or item.x == INT32_MAX or item.y == INT32_MAX
        if math.isfinite(item.z):
            alt_amsl = item.z + self.home_alt_m if item.frame in RELATIVE_ALT_FRAMES else item.z
        else:
            alt_amsl = self.home_alt_m - float(p[2])
        if unset_xy:
            lat, lon, _ = self.home.ned_to_geodetic(p)
        else:
            lat, lon = item.x * 1e-7, item.y * 1e-7
        return np.asarray(self.home.geodetic_to_ned(lat, lon, alt_amsl), float)

    # --- stepping -------------------------------------------------------------------------------------------
    def update(self, est: EstimatedState, dt_s: float, on_ground: bool, takeoff_alt_m: float) -> TrajectorySetpoint | None:
        """The setpoint of this step (``None``: motors idle on the ground: the mission over, not started yet, or
        at an item that does not lift off)."""
        if on_ground and (not self.released or self.disarm_requested):
            return None
        for _ in range(len(self.items) + 2):  # bounded: DO items complete in the same step
            if self.finished:
                if on_ground:
                    self.disarm_requested = self.rules.disarm_on_land
                    return None
                if self.nav.phase not in (NavPhase.HOLD, NavPhase.GOTO):
                    self.nav.start_hold(est)
                return self.nav.update(est, dt_s)
            item = self.items[self.current_seq]
            if not self._started:
                if on_ground and not self.rules.insert_takeoff and item.command not in (NAV_TAKEOFF, DO_CHANGE_SPEED):
                    return None  # ArduCopter: landed, only a takeoff lifts off
                if self.rules.insert_takeoff and (self._takeoff_state == "started" or on_ground) \
                        and self._takeoff_state != "done" \
                        and item.command not in (NAV_TAKEOFF, NAV_RETURN_TO_LAUNCH, NAV_LAND, DO_CHANGE_SPEED):
                    # PX4 inserts a takeoff before a mission that does not start with one
                    if self._takeoff_state == "none":
                        self._takeoff_state = "started"
                        self.nav.start_takeoff(est, max(takeoff_alt_m, -float(self.target_ned(item, est)[2])))
                    if not self.nav.takeoff_done:
                        return self.nav.update(est, dt_s)
                    self.nav.finish_takeoff(est)
                    self._takeoff_state = "done"
                    on_ground = False
                if not self._begin(item, est, on_ground):
                    continue  # a DO item: done at once
            if self._done(item, est, on_ground):
                if item.command == NAV_LAND and self.rules.disarm_on_land and not self._takeoff_follows():
                    self.disarm_requested = True  # ArduCopter's verify_land: disarm, the item stays current
                    return None
                self._complete()
                continue
            return self.nav.update(est, dt_s)
        return self.nav.update(est, dt_s)

    def _begin(self, item: MissionItemLike, est: EstimatedState, on_ground: bool) -> bool:
        """Start the item's segment; False for an item that completes at once (DO_CHANGE_SPEED)."""
        c = item.command
        self._inside_since = None
        self._hold_s = 0.0
        self._accept_m = self.rules.accept_radius_m
        if c == DO_CHANGE_SPEED:
            if math.isfinite(item.param2) and item.param2 > 0:
                self.speed_mps = float(item.param2)
            elif item.param2 == -2.0:
                self.speed_mps = None
            self._complete()
            return False
        self._started = True
        if c == NAV_TAKEOFF:
            alt = -float(self.target_ned(item, est)[2])
            if on_ground:
                self.nav.start_takeoff(est, alt)
                self._target = None
            else:
                p = np.asarray(est.pos_ned_m, float)
                self._target = np.array([p[0], p[1], -alt])
                self.nav.start_goto(est, self._target, float("nan"), self.speed_mps)
            self._accept_m = math.inf
            return True
        if c == NAV_RETURN_TO_LAUNCH:
            self.nav.start_rtl(est)
            self._target = None
            return True
        if c == NAV_LAND:
            t = self.target_ned(item, est)
            t[2] = float(est.pos_ned_m[2])  # over the point at the current height, then down
            self._target = t
            self.nav.start_goto(est, t, float("nan"), self.speed_mps)
            return True
        # NAV_WAYPOINT, NAV_LOITER_TIME
        self._target = self.target_ned(item, est)
        yaw = math.radians(item.param4) if c == NAV_WAYPOINT and math.isfinite(item.param4) else float("nan")
        self.nav.start_goto(est, self._target, yaw, self.speed_mps)
        if c == NAV_WAYPOINT and math.isfinite(item.param2) and item.param2 > 0:
            self._accept_m = float(item.param2)
        self._hold_s = float(item.param1) if math.isfinite(item.param1) and item.param1 > 0 else 0.0
        return True

    def _done(self, item: MissionItemLike, est: EstimatedState, on_ground: bool) -> bool:
        c = item.command
        p = np.asarray(est.pos_ned_m, float)
        if c == NAV_TAKEOFF and self._target is None:  # a takeoff from the ground
            if self.nav.takeoff_done:
                self.nav.finish_takeoff(est)
                return True
            return False
        if c == NAV_RETURN_TO_LAUNCH:
            return on_ground and self.nav.phase == NavPhase.LAND
        if c == NAV_LAND:
            if self.nav.phase == NavPhase.LAND:
                return on_ground
            assert self._target is not None
            if float(np.hypot(*(p[:2] - self._target[:2]))) < self.rules.accept_radius_m \
                    and self.nav.phase == NavPhase.HOLD:
                self.nav.start_land(est)
            return False
        assert self._target is not None
        hor = float(np.hypot(*(p[:2] - self._target[:2])))
        ver = abs(float(p[2] - self._target[2]))
        if self.rules.accept_sphere:
            inside = math.hypot(hor, ver) <= self._accept_m
        else:
            inside = hor <= self._accept_m and ver <= ALT_ACCEPT_M
        if c == NAV_TAKEOFF:  # in the air: the height alone
            inside = ver <= ALT_ACCEPT_M
        if not inside:
            self._inside_since = None
            return False
        if self._inside_since is None:
            self._inside_since = est.t_s
        return est.t_s - self._inside_since >= self._hold_s

    def _takeoff_follows(self) -> bool:
        """Is the next navigation item after the current one a NAV_TAKEOFF (the mission goes on after landing)?"""
        nxt = first_nav_item(self.items, self.current_seq + 1)
        return nxt is not None and nxt.command == NAV_TAKEOFF

    def _complete(self) -> None:
        self.reached.append(self.current_seq)
        self.current_seq += 1
        self._started = False
        if self.current_seq >= len(self.items):
            self.current_seq = len(self.items) - 1 if self.items else 0
            self.finished = True


__all__ = ["MissionFlight", "MissionItemLike", "MissionRules", "PX4_RULES", "first_nav_item", "DEFAULT_ACCEPT_M",
           "ALT_ACCEPT_M", "RELATIVE_ALT_FRAMES"]
