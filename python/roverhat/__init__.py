"""Drive a RoverHatGen2 from Python.

The package is the project's Rust SDK, compiled: the same client (one
command in flight, retries where they are safe, reset windows waited out),
the same serial and TCP transports, and the digital twin of the board
inside, so that programs can be written and tested without hardware::

    import roverhat

    with roverhat.Twin(seed=1).rover() as rover:
        rover.set_telemetry(True)
        rover.set_all((50, 50, 50, 50))
        print(rover.read_sensors().accel_mps2)

- :class:`Rover`: a board over a serial port (:meth:`Rover.open_serial`),
  TCP to ``rover sim --tcp`` (:meth:`Rover.connect_tcp`), or a twin;
- :class:`Sim`: the twin on the wall clock; :class:`Twin`: the twin in
  virtual time, reproducible bit for bit;
- :mod:`roverhat.errors`: the exceptions; :mod:`roverhat.aio`: the same
  calls for asyncio; :mod:`roverhat.gym`: a Gymnasium environment.

See ``docs/python.md`` for the whole API.
"""

from . import errors
from ._roverhat import (
    DeadMan,
    Reading,
    Reply,
    Rover,
    Sim,
    Stats,
    Telemetry,
    Twin,
    __version__,
)
from .errors import (
    BusyError,
    ConnectError,
    DeviceError,
    FailureError,
    InvalidCommandError,
    InvalidParamError,
    InvalidValueError,
    LinkLostError,
    NoResponseError,
    PermissionDeniedError,
    PortBusyError,
    PortNotFoundError,
    RoverError,
    TransportError,
    UsageError,
)

__all__ = [
    "BusyError",
    "ConnectError",
    "DeadMan",
    "DeviceError",
    "FailureError",
    "InvalidCommandError",
    "InvalidParamError",
    "InvalidValueError",
    "LinkLostError",
    "NoResponseError",
    "PermissionDeniedError",
    "PortBusyError",
    "PortNotFoundError",
    "Reading",
    "Reply",
    "Rover",
    "RoverError",
    "Sim",
    "Stats",
    "Telemetry",
    "TransportError",
    "Twin",
    "UsageError",
    "__version__",
    "errors",
]
