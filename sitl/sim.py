"""The Simulation: dynamics, sensors, estimator, commander + controller and the MAVLink endpoint in one loop.

Clock: the simulator time (s since boot) is the only clock; MAVLink time stamps and camera stamps use it. Physics
runs in fixed steps (400 Hz default); sensors and the estimator at every step (the IMU rate); the controller's rate
loop at ``autopilot_hz`` (400 or 250 Hz; its attitude and position loops at ``IMU_INTEG_RATE`` / ``MPC_LOOP_RATE``,
see :class:`~sitl.autopilot.control.MulticopterController`); the commander and navigator at ``MPC_LOOP_RATE``, all
on the same clock; the MAVLink endpoint is polled every ``mavlink_period_s`` of simulator time. :meth:`run` paces
the loop to wall time times ``speedup`` (if the machine cannot keep up, the simulation simply runs slower; it never
skips physics).

Step hooks (:meth:`Simulation.add_step_hook`) are called after every physics step with ``(t_s, state)``; they must
be cheap (a camera publisher copies the pose and renders in its own thread).
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable

import numpy as np

from configs.sensors import SensorConfig, load_sensors
from configs.vehicle import VehicleConfig, load_vehicle
from configs.world import Home, World
from sitl.autopilot.commander import SEV_INFO, Commander, Health
from sitl.autopilot.estimator import Estimator
from sitl.autopilot.personality import Personality, get_personality
from sitl.autopilot.types import ControllerOutput, EstimatedState, Setpoint, TrajectorySetpoint
from sitl.dynamics import QuadDynamics, RigidBodyState
from sitl.mavlink.endpoint import MavlinkEndpoint
from sitl.mavlink.link import LinkSpec
from sitl.mavlink.telemetry import VehicleSnapshot
from sitl.sensors import SensorFrame, SensorSuite

StepHook = Callable[[float, RigidBodyState], None]


class Battery:
    """A 4S LiPo by coulomb counting: current ~ idle + hover current * (thrust / hover)^1.5 while armed."""

    def __init__(self, capacity_mah: float = 5000.0, cells: int = 4, hover_current_a: float = 15.0,
                 idle_current_a: float = 0.5, internal_ohm: float = 0.02) -> None:
        self.capacity_mah = capacity_mah
        self.cells = cells
        self.hover_current_a = hover_current_a
        self.idle_current_a = idle_current_a
        self.internal_ohm = internal_ohm
        self.consumed_mah = 0.0
        self.current_a = idle_current_a

    def update(self, dt_s: float, armed: bool, thrust_norm: float, hover_thrust: float) -> None:
        rel = max(thrust_norm, 0.0) / max(hover_thrust, 1e-3)
        self.current_a = self.idle_current_a + (self.hover_current_a * rel ** 1.5 if armed else 0.0)
        self.consumed_mah += self.current_a * dt_s / 3.6

    @property
    def remaining(self) -> float:
        return max(0.0, 1.0 - self.consumed_mah / self.capacity_mah)

    @property
    def voltage_v(self) -> float:
        return self.cells * (3.5 + 0.7 * self.remaining) - self.internal_ohm * self.current_a


class Simulation:
    """One simulated vehicle. ``outs`` empty: no MAVLink endpoint (physics + autopilot only). ``home``: where it
    starts (:func:`sitl.spawn.vehicle_home`), its NED origin; the world's home when None."""

    def __init__(self, world: World, vehicle: VehicleConfig | None = None, sensors: SensorConfig | None = None,
                 personality: str | Personality = "px4", seed: int = 0, outs: list[LinkSpec] | None = None,
                 sysid: int = 1, compid: int = 1, physics_hz: float = 400.0, autopilot_hz: float = 400.0,
                 mavlink_hz: float = 100.0, signing_key: bytes | None = None, accept_unsigned: bool = True,
                 param_overrides: dict[str, float] | None = None,
                 on_log: Callable[[str], None] | None = None, home: Home | None = None) -> None:
        from sitl.autopilot.control import MulticopterController  # the vehicle engineer's module

        if not 50.0 <= physics_hz <= 2000.0:
            raise ValueError(f"physics_hz {physics_hz} outside 50..2000")
        if not 50.0 <= autopilot_hz <= physics_hz:
            raise ValueError(f"autopilot_hz {autopilot_hz} outside 50..physics_hz")
        self.world = world
        self.home = world.home if home is None else home  # the vehicle's home (sitl.spawn), the world's by default
        self.vehicle = vehicle or load_vehicle("quadx")
        self.sensor_cfg = sensors or load_sensors("default")
        self.personality = get_personality(personality) if isinstance(personality, str) else personality
        self._log = on_log or (lambda s: None)
        self.params = self.personality.load_params()
        for name, value in (param_overrides or {}).items():
            self.params.set(name, value)
        self.params.on_change(self._on_param)
        self.dt_s = 1.0 / physics_hz
        self._ap_period_s = 1.0 / autopilot_hz
        self._mav_period_s = 1.0 / mavlink_hz
        self.dynamics = QuadDynamics(self.vehicle, self.home, self.dt_s)
        self.sensors = SensorSuite(self.sensor_cfg, seed=seed)
        self.estimator = Estimator(self.sensor_cfg, self.home)
        self.commander = Commander(self.personality.commander_settings(self.params), on_event=self._event)
        self.commander.home_lla = (self.home.lat_deg, self.home.lon_deg, self.home.alt_amsl_m)
        self.personality.attach(self.commander)
        self.controller = MulticopterController(self.vehicle, self.params)
        self.battery = Battery()
        self.endpoint: MavlinkEndpoint | None = None
        if outs:
            self.endpoint = MavlinkEndpoint(self.personality, self.commander, self.params, outs, sysid, compid,
                                            signing_key=signing_key, accept_unsigned=accept_unsigned,
                                            on_log=self._log)
        self._hooks: tuple[StepHook, ...] = ()
        self.state: RigidBodyState = self.dynamics.state()
        self.est: EstimatedState | None = None
        self.output = ControllerOutput(motor_cmd_norm=np.zeros(4), thrust_norm=0.0, saturated=False)
        self.setpoint: Setpoint | None = None
        self._frame: SensorFrame | None = None
        self._last_gps = None
        self._last_gps_t = -math.inf
        self._last_baro = None
        self._last_mag = None
        self._next_ap_t = 0.0
        self._next_nav_t = 0.0
        self._nav_period_s = self._commander_period()
        self._health: Health | None = None
        self._health_key: tuple[bool, ...] | None = None
        self._first_fix_t: float | None = None
        self._origin_said = False
        self._pos_usable_said = False
        self._next_mav_t = 0.0
        self._prev_armed = False
        self.steps = 0
        self.wall_busy_s = 0.0

    # --- plumbing -----------------------------------------------------------------------------------------
    @property
    def t_s(self) -> float:
        return self.state.t_s

    def _event(self, text: str) -> None:
        self._log(f"t={self.t_s:8.3f} {text}")

    def _on_param(self, name: str, value: float) -> None:
        self.commander.apply_settings(self.personality.commander_settings(self.params))
        self._nav_period_s = self._commander_period()

    def _commander_period(self) -> float:
        """Commander / navigator period: ``1/MPC_LOOP_RATE`` (never faster than the autopilot)."""
        hz = self.params.get("MPC_LOOP_RATE") if "MPC_LOOP_RATE" in self.params else 100.0
        return max(1.0 / hz, self._ap_period_s)

    def add_step_hook(self, fn: StepHook) -> None:
        """Call ``fn(t_s, state)`` after every physics step (copy-on-write tuple: no lock in the loop)."""
        self._hooks = self._hooks + (fn,)

    def remove_step_hook(self, fn: StepHook) -> None:
        self._hooks = tuple(h for h in self._hooks if h is not fn)

    def health(self) -> Health:
        """Sensor health now (the same object while nothing changes)."""
        fresh_gps = self._last_gps is not None and self.t_s - self._last_gps_t < 1.0 and self._last_gps.fix_type >= 3
        pers = self.personality
        if fresh_gps and self._first_fix_t is None:
            self._first_fix_t = self.t_s
        since_fix = self.t_s - self._first_fix_t if self._first_fix_t is not None else -1.0
        origin = fresh_gps and since_fix >= pers.origin_delay_s  # the boot timeline: origin (and home) set
        if origin and not self._origin_said:
            self._origin_said = True
            if pers.origin_set_text:
                self.commander._text(SEV_INFO, pers.origin_set_text)
        pos_usable = origin and self.est is not None and since_fix >= pers.position_delay_s
        if pos_usable and not self._pos_usable_said:
            self._pos_usable_said = True
            if pers.gps_in_use_text:
                self.commander._text(SEV_INFO, pers.gps_in_use_text)
        key = (self._last_baro is not None, fresh_gps, pos_usable, origin)
        h = self._health
        if h is None or self._health_key != key:
            h = self._health = Health(gyro=True, accel=True, mag=self.sensor_cfg.mag.enabled, baro=key[0],
                                      gps=fresh_gps, local_position=pos_usable, global_position=origin)
            self._health_key = key
        return h

    # --- one physics step ---------------------------------------------------------------------------------
    def step(self) -> RigidBodyState:
        state = self.state
        t = state.t_s
        frame = self.sensors.sample(state)
        if frame.gps is not None:
            self._last_gps, self._last_gps_t = frame.gps, t
        if frame.baro is not None:
            self._last_baro = frame.baro
        if frame.mag is not None:
            self._last_mag = frame.mag
        self._frame = frame
        est = self.estimator.update(frame, t)
        self.est = est
        if t + 1e-9 >= self._next_ap_t:
            self._next_ap_t += self._ap_period_s
            if t - self._next_ap_t > self._ap_period_s:
                self._next_ap_t = t + self._ap_period_s
            self._autopilot(t, est)
        self.state = state = self.dynamics.step(self.output.motor_cmd_norm)
        self.steps += 1
        for hook in self._hooks:
            try:
                hook(state.t_s, state)
            except Exception as exc:  # a failing hook (camera, logger) is dropped; the vehicle keeps flying
                self._log(f"t={state.t_s:8.3f} step hook {getattr(hook, '__qualname__', hook)} failed and was "
                          f"removed: {type(exc).__name__}: {exc}")
                self.remove_step_hook(hook)
        return state

    def _autopilot(self, t: float, est: EstimatedState) -> None:
        if t + 1e-9 >= self._next_nav_t:
            self._next_nav_t += self._nav_period_s
            if t - self._next_nav_t > self._nav_period_s:
                self._next_nav_t = t + self._nav_period_s
            self._commander_step(t, est, self._nav_period_s)
        c = self.commander
        sp = self.setpoint
        if sp is None or not c.armed:
            if self.output.thrust_norm != 0.0 or self.output.motor_cmd_norm.any():
                self.output = ControllerOutput(motor_cmd_norm=np.zeros(4), thrust_norm=0.0, saturated=False)
        else:
            self.output = self.controller.update(est, sp, self._ap_period_s)

    def _commander_step(self, t: float, est: EstimatedState, dt_s: float) -> None:
        """Commander + navigator (at ``MPC_LOOP_RATE``): modes, failsafes, land detector, the next setpoint."""
        c = self.commander
        sp = c.update(t, est, dt_s, self.health(), self.output.thrust_norm)
        if c.armed != self._prev_armed:
            self._prev_armed = c.armed
            self.controller.reset()
        if c.armed:
            self.dynamics.set_hold_down(False)
        elif self.state.on_ground:
            self.dynamics.set_hold_down(True)
        self.setpoint = sp
        self.controller.set_in_air(c.in_air)  # the land detector gates the integrators and hover-thrust estimator
        if sp is None and c.armed:  # idle on the ground: reset the integrators, motors at idle
            self.controller.reset()
        self.battery.update(dt_s, c.armed, self.output.thrust_norm, c.settings.hover_thrust)

    # --- MAVLink ------------------------------------------------------------------------------------------
    def snapshot(self) -> VehicleSnapshot:
        """What telemetry reports now, stamped with the estimate's own time (``est.t_s``: the sensor sample it
        fused), so that MAVLink time T carries the pose of time T, as a camera frame stamped T shows it."""
        est = self.est
        if est is None:
            s = self.state
            est = EstimatedState(s.t_s, s.pos_ned_m * 0, s.vel_ned_mps * 0, np.array([1.0, 0, 0, 0]), np.zeros(3),
                                 np.zeros(3), self.home.lat_deg, self.home.lon_deg, self.home.alt_amsl_m)
        c = self.commander
        frame = self._frame
        sp = self.setpoint
        return VehicleSnapshot(
            t_s=est.t_s, est=est, armed=c.armed, mode=c.mode, landed_state=c.landed_state,
            in_failsafe=c.failsafe is not None, health=self.health(), armable=c.prearm_failure(self.t_s) is None,
            home_lat_deg=self.home.lat_deg, home_lon_deg=self.home.lon_deg, home_alt_amsl_m=self.home.alt_amsl_m,
            imu=frame.imu if frame is not None else None, gps=self._last_gps, baro=self._last_baro,
            mag=self._last_mag, battery_voltage_v=self.battery.voltage_v, battery_current_a=self.battery.current_a,
            battery_consumed_mah=self.battery.consumed_mah,
            battery_remaining_pct=int(round(100 * self.battery.remaining)), thrust_norm=self.output.thrust_norm,
            att_sp_q_wxyz=self.output.att_sp_q_wxyz, traj_sp=sp if isinstance(sp, TrajectorySetpoint) else None,
            orbit=c.orbit_status())

    def poll_mavlink(self) -> None:
        if self.endpoint is not None:
            # the snapshot (stamped with the estimate's time) is built only when something is due
            self.endpoint.poll(self.snapshot, self.est.t_s if self.est is not None else self.t_s)

    # --- loops --------------------------------------------------------------------------------------------
    def run_for(self, sim_s: float) -> None:
        """Advance ``sim_s`` of simulator time as fast as possible (MAVLink polled on the simulator clock)."""
        end = self.t_s + sim_s - 1e-9
        while self.t_s < end:
            self.step()
            if self.t_s + 1e-9 >= self._next_mav_t:
                self._next_mav_t = self.t_s + self._mav_period_s
                self.poll_mavlink()

    def run(self, stop: threading.Event, speedup: float = 1.0, max_sim_s: float = math.inf) -> float:
        """Run paced at ``speedup`` x real time until ``stop`` is set; returns the achieved real-time factor.

        ``stop``: anything with ``is_set()`` and ``wait(timeout)`` (a ``threading.Event``, or ``sitl.run``'s
        lock-free ``sitl.stop_signal.SignalStop`` where a signal handler sets it)."""
        if not speedup > 0:
            raise ValueError("speedup must be > 0")
        wall0, sim0 = time.monotonic(), self.t_s
        start_wall, start_sim = wall0, sim0
        chunk = self._mav_period_s
        while not stop.is_set() and self.t_s - start_sim < max_sim_s:
            w = time.monotonic()
            self.run_for(chunk)
            self.wall_busy_s += time.monotonic() - w
            ahead = (wall0 + (self.t_s - sim0) / speedup) - time.monotonic()
            if ahead > 0:
                stop.wait(ahead)
            elif ahead < -0.25:  # fell behind: do not try to catch up in a burst
                wall0, sim0 = time.monotonic(), self.t_s
        elapsed = time.monotonic() - start_wall
        return (self.t_s - start_sim) / elapsed if elapsed > 0 else math.inf

    def close(self) -> None:
        if self.endpoint is not None:
            self.endpoint.close()
            self.endpoint = None


__all__ = ["Simulation", "Battery", "StepHook"]
