"""Errors of the control loop, its sources and sinks, and the bus driver."""

from marrs.errors import ReactorError


class ControllerError(ReactorError):
    """A failure in the control loop, a source, a sink or the bus driver."""
