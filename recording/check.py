"""``pipeline check``: validate recordings against the format, one line per problem."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from recording.errors import RecordingError
from recording.reader import list_recordings, read_recording


@dataclass
class CheckReport:
    """What a check found: one line per problem (and per good file when verbose)."""

    n_files: int = 0
    n_bad: int = 0
    lines: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return self.n_files > 0 and self.n_bad == 0


def check_recordings(paths: Sequence[Path | str], verbose: bool = False) -> CheckReport:
    """Read every recording in ``paths`` (files or folders) with the validating reader.

    A file is bad when the reader raises (the line is the error, ``FILE: TOPIC at t=S s: KIND:
    WHAT``), when it is truncated or damaged and only its intact chunks could be recovered, or
    when an earlier file holds the same trial (subject, trial number and condition)."""
    files = list_recordings(paths)
    report = CheckReport(n_files=len(files))
    trials: dict[tuple[str, str, str], Path] = {}
    for path in files:
        try:
            rec = read_recording(path)
        except RecordingError as exc:
            report.n_bad += 1
            report.lines.append(str(exc))
            continue
        key = (rec.metadata["subject"], rec.metadata["trial"], rec.metadata["condition"])
        if rec.partial:
            report.n_bad += 1
            report.lines.extend(f"{path}: -: {note} (partial trial)" for note in rec.notes[:1])
        elif key in trials:
            report.n_bad += 1
            report.lines.append(
                f"{path}: -: bad id: subject {key[0]} trial {key[1]} ({key[2]}) is also "
                f"{trials[key]}"
            )
        elif verbose:
            notes = "; ".join(rec.notes)
            report.lines.append(
                f"{path}: ok ({rec.n_messages} messages{'; ' if notes else ''}{notes})"
            )
        trials.setdefault(key, path)
    return report
