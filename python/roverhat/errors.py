"""The exceptions of roverhat.

Every error raised by the package is a :class:`RoverError`. Three groups
below it match the exit codes of the ``rover`` command:

- :class:`DeviceError` (exit code 1): the board answered with an error code;
- :class:`UsageError` (exit code 2): a call the package refused before
  anything was sent;
- :class:`TransportError` (exit code 3): the link failed.

Where a builtin exception says the same thing, the class subclasses it too,
so ``except TimeoutError`` or ``except ValueError`` work as expected.

Each exception carries the SDK's message (``str(e)``), ``hint`` (what to
try next), ``command`` (the command id concerned, or ``None``) and
``exit_code``.
"""

from __future__ import annotations

from typing import Optional

__all__ = [
    "RoverError",
    "DeviceError",
    "InvalidParamError",
    "InvalidCommandError",
    "BusyError",
    "FailureError",
    "TransportError",
    "NoResponseError",
    "PortNotFoundError",
    "PermissionDeniedError",
    "PortBusyError",
    "ConnectError",
    "LinkLostError",
    "UsageError",
    "InvalidValueError",
]


class RoverError(Exception):
    """Anything that went wrong talking to a RoverHat."""

    exit_code: int = 3
    hint: str
    command: Optional[int]

    def __init__(self, message: str, hint: str = "", command: Optional[int] = None) -> None:
        super().__init__(message)
        self.hint = hint or message
        self.command = command

    def __str__(self) -> str:
        return str(self.args[0]) if self.args else ""


class DeviceError(RoverError):
    """The board answered with an error code."""

    exit_code = 1


class InvalidParamError(DeviceError, ValueError):
    """INV_PARAM: a parameter was out of range and nothing changed (D6)."""


class InvalidCommandError(DeviceError):
    """INV_CMD: the board does not know the command id (D5)."""


class BusyError(DeviceError):
    """BUSY for longer than the client waits: a reset is pending (D10)."""


class FailureError(DeviceError):
    """FAILURE: a valid command could not be carried out (D11)."""


class TransportError(RoverError):
    """The link failed."""

    exit_code = 3


class NoResponseError(TransportError, TimeoutError):
    """No answer arrived in time, after every attempt."""


class PortNotFoundError(TransportError, FileNotFoundError):
    """The serial port does not exist."""


class PermissionDeniedError(TransportError, PermissionError):
    """The operating system refused access to the port."""


class PortBusyError(TransportError):
    """Another program holds the port."""


class ConnectError(TransportError, ConnectionError):
    """A TCP connection could not be made."""


class LinkLostError(TransportError, ConnectionError):
    """The link went away: a port unplugged, the simulator stopped."""


class UsageError(RoverError):
    """A call the package cannot serve; nothing was sent."""

    exit_code = 2


class InvalidValueError(UsageError, ValueError):
    """A value out of range (a throttle of 150, motor 5); nothing was sent."""
