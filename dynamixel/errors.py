"""Errors of the shared Dynamixel knowledge: control tables and servo tables."""

from marrs.errors import ReactorError


class DynamixelError(ReactorError, ValueError):
    """Bad Dynamixel data: an unknown model, a malformed control table or servo table.
    Messages name the file or servo, the bad value and what would be valid."""
