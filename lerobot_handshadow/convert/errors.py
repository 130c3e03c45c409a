"""Errors of the conversion itself (bad recordings raise ``bag_reader.RecordingError``)."""


class ConversionError(RuntimeError):
    """A recording cannot be turned into an episode (no hand, no valid target, ...)."""
