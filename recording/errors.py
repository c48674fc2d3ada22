"""Typed errors of the recording reader: each names the file, the topic and the time."""

from __future__ import annotations

from pathlib import Path


class RecordingError(Exception):
    """A recording that cannot be used as it is; says which file, topic and time."""

    kind = "bad recording"

    def __init__(
        self, path: Path | str, what: str, topic: str | None = None, time_ns: int | None = None
    ) -> None:
        self.path = Path(path)
        self.what = what
        self.topic = topic
        self.time_ns = time_ns
        super().__init__(str(self))

    def __reduce__(self):
        return (type(self), (self.path, self.what, self.topic, self.time_ns))

    def __str__(self) -> str:
        where = self.topic or "-"
        when = "" if self.time_ns is None else f" at t={self.time_ns * 1e-9:.6f} s"
        return f"{self.path}: {where}{when}: {self.kind}: {self.what}"


class MissingFileError(RecordingError):
    kind = "missing file"


class NotMcapError(RecordingError):
    kind = "not an MCAP file"


class TruncatedError(RecordingError):
    kind = "truncated"


class DamagedError(TruncatedError):
    """Bytes changed on disk (a CRC or a record that does not match) before any intact data."""

    kind = "damaged"


class EmptyRecordingError(RecordingError):
    kind = "empty recording"


class MissingTopicError(RecordingError):
    kind = "missing topic"


class SchemaMismatchError(RecordingError):
    kind = "schema mismatch"


class NonFiniteError(RecordingError):
    kind = "non-finite value"


class TimestampError(RecordingError):
    kind = "bad timestamps"


class UnreadableFileError(RecordingError):
    kind = "unreadable file"


class LimitError(RecordingError):
    """A file, record, message or count over its limit (:mod:`recording.limits`)."""

    kind = "over a limit"


class RangeError(RecordingError):
    """A value outside its physical range (:mod:`recording.limits`): names field, value, limit."""

    kind = "value out of range"


class BadIdError(RecordingError):
    """A subject id, trial number or trial id (file name) that does not match its pattern."""

    kind = "bad id"
