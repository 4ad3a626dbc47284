"""The gateway's failures: every one is a :class:`GatewayError` (the services map them to HTTP
answers: :class:`NoAnswerError` and its :class:`UploadTimeoutError` to 504, the rest to 502)."""

from __future__ import annotations


class GatewayError(Exception):
    """Base class of every gateway failure."""


class PortError(GatewayError):
    """The serial port cannot be opened."""


class NoAnswerError(GatewayError):
    """No valid status packet after all retries (device absent, wrong id, or a link too noisy)."""


class DeviceError(GatewayError):
    """The device answered with an error in its status packet."""

    def __init__(self, message: str, error: int, flags: int = 0) -> None:
        super().__init__(message)
        self.error = error
        self.flags = flags


class WrongModelError(GatewayError):
    """The device at this id is not a DLCC gateway."""


class LayoutMismatchError(GatewayError):
    """The device's control-table layout version differs from the one this client speaks."""


class WrongDofError(GatewayError):
    """The controller has a different number of joints than the arm attached to the gateway."""


class TableTooLargeError(GatewayError):
    """The encoded controller does not fit in the device's slot."""


class VerificationError(GatewayError):
    """The device's CRC-32 of the uploaded slot does not match the host's."""


class ArmRefusedError(DeviceError):
    """The device refused to arm (slot CRC or header check failed)."""


class UploadTimeoutError(NoAnswerError):
    """The upload did not finish within its deadline."""


class DeviceRunningError(GatewayError):
    """The device is running a controller: an upload would halt the arm mid-motion."""


class SlotMismatchError(GatewayError):
    """The controller in the device's slot is not the one the caller meant to run."""
