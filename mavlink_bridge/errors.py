"""The bridge's exceptions: every refusal or failure is one of these, with a message that says what and why."""

from __future__ import annotations


class BridgeError(RuntimeError):
    """Base of every error the bridge raises."""


class LinkError(BridgeError):
    """The link cannot be opened, is closed, or no autopilot answers on it."""


class UnsupportedAutopilot(BridgeError):
    """The heartbeat names an autopilot other than PX4 (12) or ArduPilot (3)."""


class CommandTimeout(BridgeError):
    """No matching COMMAND_ACK after all retransmissions."""

    def __init__(self, command: int, name: str, attempts: int, waited_s: float) -> None:
        self.command = command
        self.attempts = attempts
        super().__init__(f"{name} ({command}): no COMMAND_ACK after {attempts} transmissions ({waited_s:.2f} s)")


class CommandRefused(BridgeError):
    """The autopilot answered with a final result other than ACCEPTED."""

    def __init__(self, command: int, name: str, result: int, result_name: str) -> None:
        self.command = command
        self.result = result
        self.result_name = result_name
        super().__init__(f"{name} ({command}) refused by the autopilot: {result_name} ({result})")


class ParamFailure(BridgeError):
    """A parameter could not be read or written (unknown, timeout, value refused)."""


class SetpointError(BridgeError, ValueError):
    """A setpoint that must not be sent: non-finite, out of bounds, or not expressible in the autopilot's dialect."""


class ModeError(BridgeError, ValueError):
    """A flight-mode name the autopilot's dialect does not know."""
