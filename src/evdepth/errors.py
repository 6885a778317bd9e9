"""Errors raised for bad user input (files, fields, config values) and an unusable tracking store."""


class EvdepthInputError(ValueError):
    """A file, field or configuration value is not what evdepth expects.

    The message always names the offending source (file path or config key), the field, what was
    found and what was expected, so that a user can fix the input without reading the code.
    """


def input_error(source: str, field: str, expected: str, found: object) -> EvdepthInputError:
    """Build an :class:`EvdepthInputError` with the project's uniform message layout."""
    return EvdepthInputError(f"{source}: field '{field}': expected {expected}, found {found}")


class TrackingStoreError(RuntimeError):
    """The MLflow tracking store cannot be used; the message names the URI and what went wrong.

    Defined here, not in :mod:`evdepth.tracking`, so that every app can report it as one line without
    importing MLflow."""
