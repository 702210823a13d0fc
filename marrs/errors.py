"""Errors. `ReactorError` is the root of every project error (marrs is the most
upstream package, so the root lives here); each package derives its own base."""


class ReactorError(Exception):
    """Base of every project error; the CLI prints these as one line, no traceback."""


class MarrsError(ReactorError):
    """A failure in the body model, the data layer or the model."""


class DataError(MarrsError, ValueError):
    """Bad motion data: names the file, the key and what was expected."""


class MocapError(DataError):
    """Bad motion-capture input (a BVH or AMASS file, a name map, landmarks): names the
    file and line, the joint or the field, and what would be valid."""
