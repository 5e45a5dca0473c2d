"""Typed planning faults: the mission reads ``PlanningError.fault`` to decide (hold, re-plan with slower limits, abort)."""

from __future__ import annotations

import enum


class PlanFault(enum.Enum):
    """Why a plan could not be made."""

    BAD_INPUT = "bad_input"  # non-finite points/velocities/times, wrong shapes, fewer than two points
    ZERO_LENGTH = "zero_length"  # start and goal coincide (after merging duplicate points): nothing to fly
    ZERO_DURATION = "zero_duration"  # a segment time is not positive
    INFEASIBLE = "infeasible"  # the velocity/acceleration bounds cannot be met (boundary speed over a bound, ...)
    SOLVER_FAILED = "solver_failed"  # OSQP stopped without a solution (iteration limit, numerical trouble)


class PlanningError(ValueError):
    """A plan that cannot be made; ``fault`` is the typed reason, the message says what and which value."""

    def __init__(self, fault: PlanFault, message: str) -> None:
        self.fault = fault
        super().__init__(f"{fault.value}: {message}")
