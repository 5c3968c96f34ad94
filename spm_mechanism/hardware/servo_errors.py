"""What goes wrong with the servos: one family of exceptions for the driver and its serial link.

:class:`ServoError` is any servo problem; :mod:`spm_mechanism.hardware.servo_link` raises
:class:`ServoCommError` when the port's other end is gone, :mod:`spm_mechanism.hardware.servo`
all four.  They live apart from both so that the link can raise them without importing the
driver that is built on it.
"""


class ServoError(RuntimeError):
    """Any servo problem."""


class LimitError(ServoError, ValueError):
    """A goal outside the software limits (nothing was sent)."""


class ServoCommError(ServoError):
    """Communication failed beyond the retry budget, or the port could not be used."""


class ServoHardwareError(ServoError):
    """A servo raised its alert bit; ``.status`` maps id -> Hardware Error Status."""

    def __init__(self, message: str, status: dict[int, int]) -> None:
        super().__init__(message)
        self.status = status
