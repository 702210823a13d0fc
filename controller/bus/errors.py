"""Bus driver errors: configuration, communication and servo status kept apart.

Communication errors mean the bytes did not make it (timeout, corrupt reply,
port gone); servo status errors mean a servo answered and said no (error byte
of its status packet) or reported a hardware error. Both name the servo id,
the register and how many tries were made.
"""

from __future__ import annotations

from controller.errors import ControllerError


class BusError(ControllerError):
    """Any failure of the Dynamixel bus driver."""


class BusConfigError(BusError, ValueError):
    """Bad input: servo table, port, baud rate, goal values. Nothing was moved."""


class CommunicationError(BusError):
    """No valid reply: the packet or its answer was lost, late or corrupt."""

    def __init__(self, what: str, servo: str, register: str, tries: int, detail: str):
        self.servo, self.register, self.tries, self.detail = servo, register, tries, detail
        super().__init__(f"{what} {register} of {servo} failed after {tries} tr{'y' if tries == 1 else 'ies'}: {detail}")


class PortLostError(CommunicationError):
    """The serial port itself failed (unplugged adapter, closed pty)."""

    def __init__(self, what: str, path: str, detail: str):
        self.servo, self.register, self.tries, self.detail, self.path = "every servo", "-", 1, detail, path
        BusError.__init__(self, f"{what}: serial port {path} failed: {detail}")


class ServoStatusError(BusError):
    """A servo answered with an error in its status packet."""

    def __init__(self, what: str, servo: str, register: str, tries: int, detail: str, error_byte: int):
        self.servo, self.register, self.tries, self.error_byte = servo, register, tries, error_byte
        super().__init__(f"{what} {register} of {servo} refused after {tries} tr{'y' if tries == 1 else 'ies'}: {detail}")


class HardwareFaultError(ServoStatusError):
    """One or more servos report Hardware Error Status bits (overload, overheating...)."""

    def __init__(self, faults: dict[str, str], bits: dict[int, int]):
        self.faults, self.bits = faults, bits
        listing = "; ".join(f"{s}: {d}" for s, d in faults.items())
        BusError.__init__(self, f"hardware error on {len(faults)} servo(s): {listing} "
                          "(torque is off; fix the cause, then `reactor bus reboot --port PORT --robot ROBOT` "
                          "clears it)")
        self.servo, self.register, self.tries, self.error_byte = ", ".join(faults), "hardware_error_status", 1, 0


class SafeStopError(BusError):
    """The driver stopped the robot (torque off) after a fatal error; `cause` says why."""
