"""``pipeline status`` (what is stale and why) and ``pipeline inspect`` (open a stage's or a trial's
Rerun recording).

``status`` asks DVC (``dvc status --json``) and says, per stage, which dependency, parameter or
output changed. ``inspect STAGE`` finds the stage's ``.rrd`` among its ``dvc.yaml`` outputs;
``inspect TRIAL`` (a recording's file stem, e.g. ``S01_T03_obstacle``) writes the raw view of that
recording on the fly. Where there is no display, the command that opens the file is printed.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import yaml


def _dvc(*args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "DVC_NO_ANALYTICS": "1"}
    dvc = shutil.which("dvc", path=str(Path(sys.executable).parent)) or "dvc"
    return subprocess.run([dvc, *args], capture_output=True, text=True, env=env, check=False)


def _describe(change: Any) -> list[str]:
    """Lines of one stage's entry of ``dvc status --json``."""
    if isinstance(change, str):
        return [change]
    lines = []
    for entry in change:
        if isinstance(entry, str):
            lines.append(entry)
            continue
        for kind, what in entry.items():
            if isinstance(what, dict):
                items = ", ".join(
                    f"{k} ({v if isinstance(v, str) else 'changed'})" for k, v in what.items()
                )
            else:
                items = str(what)
            lines.append(f"{kind}: {items}")
    return lines


def status_lines() -> tuple[list[str], int]:
    """(lines, exit code): one block per stale stage, or that everything is up to date."""
    res = _dvc("status", "--json")
    if res.returncode != 0:
        return [f"status: dvc status failed: {res.stderr.strip()}"], 2
    data = json.loads(res.stdout or "{}")
    if not data:
        return ["status: every stage is up to date"], 0
    lines = []
    for stage, change in data.items():
        lines.append(f"{stage}: stale")
        lines.extend(f"  {line}" for line in _describe(change))
    return lines, 0


def stage_recordings(dvc_yaml: Path | str = "dvc.yaml") -> dict[str, Path]:
    """stage name -> its ``.rrd`` output, from ``dvc.yaml``."""
    stages = (yaml.safe_load(Path(dvc_yaml).read_text()) or {}).get("stages", {})
    out = {}
    for name, stage in stages.items():
        for o in stage.get("outs", []) if isinstance(stage, dict) else []:
            path = next(iter(o)) if isinstance(o, dict) else o
            if str(path).endswith(".rrd"):
                out[name] = Path(path)
    return out


def recording_for(target: str, raw_dir: Path, out_dir: Path) -> Path:
    """The ``.rrd`` of a stage, or the raw view of one trial's recording (written on the fly)."""
    rrds = stage_recordings()
    if target in rrds:
        if not rrds[target].is_file():
            raise FileNotFoundError(f"{rrds[target]}: missing (run `pipeline reproduce {target}`)")
        return rrds[target]
    mcap = raw_dir / f"{Path(target).stem}.mcap"
    if not mcap.is_file():
        known = ", ".join(sorted(rrds))
        raise FileNotFoundError(f"{target}: neither a stage with a recording ({known}) nor {mcap}")
    from recording.reader import read_recording
    from views.record import write_record_view

    return write_record_view(read_recording(mcap), out_dir / f"{mcap.stem}.rrd")


def has_display() -> bool:
    return sys.platform == "darwin" or bool(
        os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
    )


def open_command(path: Path) -> list[str]:
    viewer = shutil.which("rerun", path=str(Path(sys.executable).parent)) or "rerun"
    return [viewer, str(path)]
