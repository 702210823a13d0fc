"""Errors of the simulation and the virtual servo chain."""

from marrs.errors import ReactorError


class SimError(ReactorError):
    """A failure in the MuJoCo scene, rendering or the virtual servo chain."""
