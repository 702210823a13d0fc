"""Errors of the evaluation package; all derive from `EvalError`."""

from marrs.errors import MarrsError


class EvalError(MarrsError):
    """A failure in evaluation: bad inputs, a mismatched evaluator, a bad protocol."""


class LayoutError(EvalError, ValueError):
    """Motion handed to the evaluator is not in the layout it was trained on."""


class EvaluatorCheckpointError(EvalError):
    """An evaluator checkpoint is missing, unreadable or does not fit the code."""
