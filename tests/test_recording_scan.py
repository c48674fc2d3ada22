"""The bounded MCAP scan and the bulk decoder: same content as the mcap library, same frames as
the per-message path, and memory that stays bounded whatever a file claims."""

from __future__ import annotations

import contextlib
import io
import json
import tracemalloc
from pathlib import Path

import numpy as np
import pytest
from bad_recordings import KINDS
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer
from mcap_edit import decode, encode
from recording_factory import make_trial

from recording import reader
from recording.limits import LIMITS
from recording.mcap_scan import IN_MEMORY_BYTES, scan
from recording.writer import write_recording


def _file(tmp_path: Path, condition: str = "obstacle", name: str = "S01_T01_x.mcap") -> Path:
    return write_recording(tmp_path / name, make_trial(condition, duration_s=3.0))


def _library_messages(path: Path) -> dict[int, list[tuple[int, bytes]]]:
    out: dict[int, list] = {}
    with open(path, "rb") as fh:
        for _, ch, m in make_reader(fh).iter_messages(log_time_order=False):
            out.setdefault(ch.id, []).append((m.log_time, m.data))
    return out


@pytest.mark.parametrize("streamed", [False, True])
def test_scan_finds_what_the_mcap_library_finds(tmp_path, monkeypatch, streamed):
    path = _file(tmp_path)
    if streamed:  # record by record from the file instead of one read
        monkeypatch.setattr("recording.mcap_scan.IN_MEMORY_BYTES", 0)
    sc = scan(path)
    assert sc.damage is None
    ref = _library_messages(path)
    assert set(sc.times) == set(ref)
    for cid, msgs in ref.items():
        assert sc.times[cid] == [t for t, _ in msgs]
        assert sc.payloads[cid] == [d for _, d in msgs]
    with open(path, "rb") as fh:
        meta = {m.name: m.metadata for m in make_reader(fh).iter_metadata()}
    assert sc.metadata == meta
    assert {c.topic for c in sc.channels.values()} == {
        "/gaze", "/imu/joints", "/glove", "/stereo/points", "/sync", "/events"
    }  # fmt: skip


@pytest.mark.parametrize("compression", [CompressionType.NONE, CompressionType.LZ4, None])
def test_other_writers_layouts_read_the_same(tmp_path, compression):
    """Uncompressed and lz4 chunks, and a file without chunks, give the same recording."""
    path = _file(tmp_path)
    parts = decode(path.read_bytes())
    out = io.BytesIO()
    w = Writer(
        out,
        compression=compression or CompressionType.NONE,
        use_chunking=compression is not None,
    )
    w.start()
    for sid, (name, enc, data) in sorted(parts.schemas.items()):
        assert w.register_schema(name, enc, data) == sid
    for cid, (topic, sid, enc, meta) in sorted(parts.channels.items()):
        assert w.register_channel(topic, enc, sid, meta) == cid
    for name, meta in parts.metadata:
        w.add_metadata(name, meta)
    for cid, t, data in parts.messages:
        w.add_message(cid, t, data, t)
    w.finish()
    other = tmp_path / "S01_T01_y.mcap"
    other.write_bytes(out.getvalue())
    a, b = reader.read_recording(path), reader.read_recording(other)
    assert not b.partial
    for topic, frame in a.frames.items():
        assert frame.equals(b.frames[topic]), topic


def test_bulk_and_per_message_paths_give_the_same_frames(tmp_path, monkeypatch):
    for condition in ("free", "obstacle"):
        path = _file(tmp_path, condition, f"S01_T01_{condition}.mcap")
        bulk = reader.read_recording(path)
        with monkeypatch.context() as m:
            m.setattr(reader, "_bulk_fields", lambda topic, raw: None)
            each = reader.read_recording(path)
        for topic, frame in bulk.frames.items():
            assert frame.equals(each.frames[topic]), topic
            assert list(frame.dtypes) == list(each.frames[topic].dtypes)


def test_bulk_path_is_the_one_taken_for_the_formats_own_files(tmp_path, monkeypatch):
    seen = []
    real = reader._each_payload

    def spy(path, topic, *rest):
        seen.append(topic)
        return real(path, topic, *rest)

    monkeypatch.setattr(reader, "_each_payload", spy)
    reader.read_recording(_file(tmp_path))
    assert sorted(seen) == ["/events", "/sync"]  # the device topics go through the bulk path


def test_key_order_and_whitespace_do_not_matter(tmp_path):
    path = _file(tmp_path)
    parts = decode(path.read_bytes())
    parts.messages = [
        (c, t, json.dumps(dict(reversed(list(json.loads(d).items()))), indent=1).encode())
        for c, t, d in parts.messages
    ]
    parts.schemas = {
        sid: (name, enc, json.dumps(json.loads(data), indent=2).encode())
        for sid, (name, enc, data) in parts.schemas.items()
    }
    other = tmp_path / "S01_T01_y.mcap"
    other.write_bytes(encode(parts))
    a, b = reader.read_recording(path), reader.read_recording(other)
    for topic, frame in a.frames.items():
        assert frame.equals(b.frames[topic]), topic


def test_a_mix_of_null_and_present_obstacles_reads_message_by_message(tmp_path):
    path = _file(tmp_path)
    parts = decode(path.read_bytes())
    cid = parts.channel_of("/stereo/points")
    idx = [i for i, m in enumerate(parts.messages) if m[0] == cid][5]
    c, t, data = parts.messages[idx]
    obj = json.loads(data)
    obj["obstacle"] = None
    parts.messages[idx] = (c, t, json.dumps(obj).encode())
    other = tmp_path / "S01_T01_y.mcap"
    other.write_bytes(encode(parts))
    frame = reader.read_recording(other).frames["/stereo/points"]
    assert np.isnan(frame["obstacle_x"].to_numpy()[5])
    assert np.isfinite(np.delete(frame["obstacle_x"].to_numpy(), 5)).all()


def _peak(fn) -> int:
    tracemalloc.start()
    with contextlib.suppress(reader.RecordingError):
        fn()
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return peak


@pytest.mark.parametrize(
    ("kind", "bound"),
    [
        ("file over the size limit", 1 << 20),  # refused before it is read
        ("chunk claims 1 TiB", 4 << 20),  # refused before it is decompressed
        ("zstd bomb (200 MB in a 64 KB chunk)", 4 << 20),  # decompressed into 64 KB at most
        ("30 MB glove message", 3 * 30 << 20),  # one chunk under the chunk limit
    ],
)
def test_memory_stays_bounded(tmp_path, kind, bound):
    path = KINDS[kind].make(tmp_path)
    assert _peak(lambda: reader.read_recording(path)) < bound


def test_large_files_are_streamed_not_read_whole(tmp_path, monkeypatch):
    """Over IN_MEMORY_BYTES the scan reads one record at a time: no read asks for more than
    the largest record, whatever the file size."""
    path = write_recording(tmp_path / "S01_T01_long.mcap", make_trial("obstacle", 30.0))
    reads: list[int] = []

    class Spy(io.FileIO):
        def read(self, n=-1):
            reads.append(n)
            return super().read(n)

    monkeypatch.setattr("recording.mcap_scan.IN_MEMORY_BYTES", 0)
    monkeypatch.setattr("recording.mcap_scan.open", lambda p, mode: Spy(p, "r"), raising=False)
    assert scan(path).damage is None
    size = path.stat().st_size
    assert -1 not in reads and max(reads) <= 64 * 1024 < size / 4
    assert IN_MEMORY_BYTES >= 1 << 20


def test_limits_can_be_tightened_per_call(tmp_path):
    path = _file(tmp_path)
    tight = type(LIMITS)(**{**LIMITS.__dict__, "max_messages": {**LIMITS.max_messages,
                                                                  "/gaze": 10}})  # fmt: skip
    with pytest.raises(reader.LimitError, match="more than 10 messages") as info:
        reader.read_recording(path, tight)
    assert info.value.topic == "/gaze" and info.value.time_ns is not None


def test_read_truth_reads_metadata_only(tmp_path):
    path = _file(tmp_path)
    assert reader.read_truth(path) == make_trial("obstacle", duration_s=3.0).truth
    assert reader.read_truth(tmp_path / "nope.mcap") is None
    (tmp_path / "bad").mkdir()
    bad = KINDS["ground truth not an object"].make(tmp_path / "bad")
    assert reader.read_truth(bad) is None
