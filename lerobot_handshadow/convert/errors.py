"""Errors of the conversion itself (bad recordings raise ``bag_reader.RecordingError``)."""


class ConversionError(RuntimeError):
    """A recording cannot be turned into an episode (no hand, no valid target, ...)."""


class DatasetWriteError(ConversionError):
    """The dataset writer failed: the whole run stops (no recording can be left out of it)."""


class NoEpisodeError(ConversionError):
    """No recording of the run gave an episode; :attr:`skipped` says why for each."""

    def __init__(self, message: str, skipped: list) -> None:
        super().__init__(message)
        self.skipped = skipped
        """The recordings left out (``quality.SkippedRecording``), each with its error."""
