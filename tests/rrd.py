"""Reading ``.rrd`` files back in tests: which entities hold how many rows on which timelines."""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

import rerun as rr


def rrd_summary(path: Path | str) -> dict[str, dict]:
    """``{entity_path: {"rows": n, "timelines": set, "static": bool}}`` of a recording file."""
    out: dict[str, dict] = defaultdict(lambda: {"rows": 0, "timelines": set(), "static": False})
    for chunk in rr.chunk.RrdReader(Path(path)).stream():
        entry = out[chunk.entity_path]
        entry["rows"] += chunk.num_rows
        entry["timelines"].update(chunk.timeline_names)
        entry["static"] |= chunk.is_static
    return dict(out)


def rrd_has_blueprint(path: Path | str) -> bool:
    return len(rr.chunk.RrdReader(Path(path)).blueprints()) > 0


def rrd_components(path: Path | str, entity: str) -> set[str]:
    """Names of the component columns logged at ``entity`` (``Mesh3D:vertex_positions``, ...)."""
    names: set[str] = set()
    for chunk in rr.chunk.RrdReader(Path(path)).stream():
        if chunk.entity_path == entity:
            names.update(chunk.to_record_batch().schema.names)
    return names
