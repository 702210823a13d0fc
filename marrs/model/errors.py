"""Errors of the model layer: configs, checkpoints, streaming input."""

from marrs.errors import MarrsError


class ModelError(MarrsError):
    """A failure in the model, its sampling or its checkpoints."""


class ConfigError(ModelError, ValueError):
    """A model or training config that cannot be built: names the field and the valid choices."""


class CheckpointError(ModelError):
    """A checkpoint that is missing, corrupt, or does not match the code or the data."""


class InputError(ModelError, ValueError):
    """Motion handed to the model with the wrong shape or non-finite values."""
