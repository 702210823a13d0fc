"""Errors of robot descriptions and retargeting."""

from marrs.errors import ReactorError


class RetargetError(ReactorError):
    """A bad robot description, an unknown robot, or a pose that cannot be retargeted."""
