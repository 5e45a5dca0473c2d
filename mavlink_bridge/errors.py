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
    """The autopilot answered with a final result other than ACCEPTED.

    ``result_param2``: the ACK's extra result (ArduPilot and PX4 put a reason code there for some commands);
    ``reasons``: the autopilot's STATUSTEXTs received around the command (e.g. "Mode change to GUIDED failed:
    requires position"), attached by :class:`~mavlink_bridge.vehicle.Vehicle`.
    """

    def __init__(self, command: int, name: str, result: int, result_name: str, result_param2: int = 0,
                 reasons: tuple[str, ...] = ()) -> None:
        self.command = command
        self.name = name
        self.result = result
        self.result_name = result_name
        self.result_param2 = result_param2
        self.reasons = tuple(reasons)
        text = f"{name} ({command}) refused by the autopilot: {result_name} ({result})"
        if result_param2:
            text += f", result_param2 {result_param2}"
        if self.reasons:
            text += ": " + "; ".join(f'"{r}"' for r in self.reasons)
        super().__init__(text)

    def with_reasons(self, reasons: tuple[str, ...]) -> "CommandRefused":
        """The same refusal with the autopilot's texts attached."""
        return CommandRefused(self.command, self.name, self.result, self.result_name, self.result_param2, reasons)


class NotReady(BridgeError, TimeoutError):
    """The vehicle is not ready for an autonomous flight (``missing`` lists what is not there yet)."""

    def __init__(self, missing: tuple[str, ...], waited_s: float | None = None, disarmed: bool = False) -> None:
        self.missing = tuple(missing)
        head = "not ready" if waited_s is None else f"not ready after {waited_s:.1f} s"
        tail = "; the bridge disarmed the vehicle on the ground" if disarmed else ""
        super().__init__(f"{head}: missing {', '.join(self.missing)}{tail}")


class ParamFailure(BridgeError):
    """A parameter could not be read or written (unknown, timeout, value refused)."""


class SetpointError(BridgeError, ValueError):
    """A setpoint that must not be sent: non-finite, out of bounds, or not expressible in the autopilot's dialect."""


class ModeError(BridgeError, ValueError):
    """A flight-mode name the autopilot's dialect does not know."""


class ModeNotConfirmed(BridgeError, TimeoutError):
    """A mode change was accepted, but no heartbeat showed the new mode within the wait."""
