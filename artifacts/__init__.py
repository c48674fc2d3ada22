"""How the pipeline writes its artifacts: atomically, as portable files.

Every output goes to a temporary name beside its target and is renamed when complete, so a
crashed or interrupted stage never leaves a half-written file under an output's real name (which
DVC would take for a finished output). This package is a bottom layer: every other package of the
project may use it, and it imports none of them. :mod:`artifacts.checks` holds the range checks
of the typed configs (one message format, which the params loader prefixes with the file).
"""

from artifacts.atomic import (
    atomic_path,
    finite_or_none,
    headline,
    json_ready,
    rerun_file,
    write_csv,
    write_json,
    write_parquet,
    write_text,
)

__all__ = [
    "atomic_path",
    "finite_or_none",
    "headline",
    "json_ready",
    "rerun_file",
    "write_csv",
    "write_json",
    "write_parquet",
    "write_text",
]
