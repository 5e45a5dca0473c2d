"""Following a planned trajectory with the geometric path-following controller, one step per telemetry sample.

The loop a companion runs: on each new position sample (autopilot clock ``t_s``), the reference is sampled at the
time since the start, the controller steps with the measured specific force where streamed (hover-thrust estimate),
and the output goes to the bridge. Pure: no I/O, the clock is the samples' stamps.
"""

from __future__ import annotations

import math

import numpy as np

from companion.control.geometric import GeometricController
from companion.control.types import ControlOutput
from companion.estimation.pose import Pose
from companion.planning.reference import Reference, Trajectory, sample


class PathFollower:
    """``start(trajectory, t0_s)``, then ``step(pose, t_s, accel_frd_mps2, yaw_rad)`` per telemetry sample."""

    def __init__(self, controller: GeometricController) -> None:
        self.controller = controller
        self.trajectory: Trajectory | None = None
        self.t0_s = math.nan
        self._last_t = math.nan
        self.last_reference: Reference | None = None
        self._last_out: ControlOutput | None = None

    def start(self, trajectory: Trajectory, t0_s: float) -> None:
        self.trajectory = trajectory
        self.t0_s = float(t0_s)
        self._last_t = float(t0_s)
        self._last_out = None
        self.controller.reset()

    def elapsed(self, t_s: float) -> float:
        return t_s - self.t0_s

    def finished(self, t_s: float) -> bool:
        return self.trajectory is not None and self.elapsed(t_s) > self.trajectory.duration_s

    def step(self, pose: Pose, t_s: float, accel_frd_mps2: np.ndarray | None, yaw_rad: float) -> ControlOutput:
        """One controller step at ``t_s``; ``dt`` from the previous call (0.02 s for the first). A repeated stamp
        (the mission stepped again on the same sample for a new frame) returns that stamp's output again: the
        controller's integral and hover-thrust estimate advance once per sample."""
        assert self.trajectory is not None, "start() first"
        if t_s == self._last_t and self._last_out is not None:
            return self._last_out
        dt = t_s - self._last_t
        self._last_t = t_s
        if not (math.isfinite(dt) and dt > 0.0):
            dt = 0.02
        ref = sample(self.trajectory, self.trajectory.t_knots_s[0] + max(0.0, self.elapsed(t_s)))
        self.last_reference = ref
        f_z = float(accel_frd_mps2[2]) if accel_frd_mps2 is not None else None
        self._last_out = self.controller.step(pose.pos_ned_m, pose.vel_ned_mps, pose.q_wxyz, ref, yaw_rad, dt, 0.0,
                                              f_z)
        return self._last_out
