"""Corruptions of a recording as printable recipes, the hypothesis strategies that draw them, and
the seed corpus of the recipes that once broke the reader.

A recipe is plain data (tuples of strings and numbers), so that a failing case that hypothesis
prints can be pasted into :data:`CORPUS`; :func:`apply` turns it into the bytes of a file:

* ``("bytes", base, ops)``: byte-level damage of a whole file: ``("flip", where, bit)``,
  ``("set", where, byte)``, ``("cut", where)``, ``("insert", where, hex)``, ``("delete", where,
  n)``, ``("dup", where, n)``; ``where`` in [0, 1) is a position as a fraction of the length.
* ``("parts", base, ops)``: record-level changes, the file written again by the mcap writer:
  ``("payload", where, field, json[, topic])`` (a field set to a JSON text, or the whole
  payload when ``field`` is None; ``where`` among the messages of ``topic`` when given),
  ``("drop_field", where, field)``, ``("swap", where, where2)``, ``("dup", where)``,
  ``("drop", where, n)``, ``("drop_topic", topic)``, ``("time", where, delta)``,
  ``("channel", where, cid)``, ``("schema", name, key, value)``, ``("meta", record, key, value)``
  (value None deletes the key) and ``("meta_json", record, json)``.

``base`` is ``"free"`` or ``"obstacle"``: a one-second trial of :func:`make_trial`.
"""

from __future__ import annotations

import functools
import json
import math

from hypothesis import strategies as st
from mcap_edit import Parts, decode, encode
from recording_factory import make_trial

from recording import vocabulary as fmt
from recording.writer import write_recording

BASES = ("free", "obstacle")


@functools.cache
def base_bytes(base: str, tmp: str) -> bytes:
    from pathlib import Path

    path = write_recording(Path(tmp) / f"base_{base}.mcap", make_trial(base, duration_s=1.0))
    return path.read_bytes()


@functools.cache
def _parts(data: bytes) -> Parts:
    return decode(data)


def _at(where: float, n: int) -> int:
    return min(int(where * n), max(n - 1, 0))


# ------------------------------------------------------------------------------------ apply
def _bytes_op(data: bytearray, op: tuple) -> bytearray:
    kind, where, *arg = op
    i = _at(where, len(data))
    if not data:
        return data
    if kind == "flip":
        data[i] ^= 1 << arg[0]
    elif kind == "set":
        data[i] = arg[0]
    elif kind == "cut":
        del data[i:]
    elif kind == "insert":
        data[i:i] = bytes.fromhex(arg[0])
    elif kind == "delete":
        del data[i : i + arg[0]]
    elif kind == "dup":
        data[i:i] = data[i : i + arg[0]]
    return data


def _copy(parts: Parts) -> Parts:
    return Parts(
        schemas=dict(parts.schemas),
        channels={k: (t, s, e, dict(m)) for k, (t, s, e, m) in parts.channels.items()},
        messages=list(parts.messages),
        metadata=[(n, dict(m)) for n, m in parts.metadata],
    )


def _parts_op(p: Parts, op: tuple) -> None:
    kind, *arg = op
    msgs = p.messages
    if kind == "drop_topic":
        cids = {c for c, ch in p.channels.items() if ch[0] == arg[0]}
        p.messages = [m for m in msgs if m[0] not in cids]
        return
    if kind == "schema":
        name, key, value = arg
        for sid, (n, enc, data) in list(p.schemas.items()):
            if n == name:
                schema = {"name": n, "encoding": enc, "data": data}
                schema[key] = value.encode() if key == "data" else value
                p.schemas[sid] = (schema["name"], schema["encoding"], schema["data"])
        return
    if kind in ("meta", "meta_json"):
        record = arg[0]
        for name, meta in p.metadata:
            if name == record:
                if kind == "meta_json":
                    meta["json"] = arg[1]
                elif arg[2] is None:
                    meta.pop(arg[1], None)
                else:
                    meta[arg[1]] = arg[2]
        return
    if not msgs:
        return
    i = _at(arg[0], len(msgs))
    if kind == "payload" and len(arg) == 4:  # a message of the given topic
        cids = {c for c, ch in p.channels.items() if ch[0] == arg[3]}
        rows = [k for k, m in enumerate(msgs) if m[0] in cids]
        i = rows[_at(arg[0], len(rows))]
    cid, t, data = msgs[i]
    if kind == "payload" and arg[1] is None:
        msgs[i] = (cid, t, arg[2].encode("utf-8", "surrogatepass"))
    elif kind in ("payload", "drop_field"):
        try:  # the payload may be anything by now: then the op does nothing
            obj = json.loads(data)
            if kind == "payload":
                obj[arg[1]] = json.loads(arg[2])
            else:
                del obj[arg[1]]
            new = json.dumps(obj).encode()
        except (ValueError, TypeError, KeyError, IndexError, RecursionError):
            return
        msgs[i] = (cid, t, new)
    elif kind == "swap":
        j = _at(arg[1], len(msgs))
        msgs[i], msgs[j] = msgs[j], msgs[i]
    elif kind == "dup":
        msgs.insert(i + 1, msgs[i])
    elif kind == "drop":
        del msgs[i : i + arg[1]]
    elif kind == "time":
        msgs[i] = (cid, min(max(t + arg[1], 0), 2**64 - 1), data)
    elif kind == "channel":
        msgs[i] = (arg[1], t, data)


def apply(recipe: tuple, tmp: str) -> bytes:
    """The bytes of the file a recipe describes."""
    level, base, ops = recipe
    data = base_bytes(base, tmp)
    if level == "bytes":
        out = bytearray(data)
        for op in ops:
            out = _bytes_op(out, op)
        return bytes(out)
    parts = _copy(_parts(data))
    for op in ops:
        _parts_op(parts, op)
    return encode(parts)


# ------------------------------------------------------------------------------- strategies
_where = st.floats(0.0, 0.999999, allow_nan=False)

_byte_op = st.one_of(
    st.tuples(st.just("flip"), _where, st.integers(0, 7)),
    st.tuples(st.just("set"), _where, st.integers(0, 255)),
    st.tuples(st.just("cut"), _where),
    st.tuples(st.just("insert"), _where, st.binary(min_size=1, max_size=24).map(bytes.hex)),
    st.tuples(st.just("delete"), _where, st.integers(1, 64)),
    st.tuples(st.just("dup"), _where, st.integers(1, 4096)),
)

byte_recipes = st.tuples(
    st.just("bytes"), st.sampled_from(BASES), st.lists(_byte_op, min_size=1, max_size=3)
)

_numbers = st.one_of(
    st.integers(-(2**70), 2**70),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from(
        [1e12, -1e12, 1e308, 5e-324, 4095, 4096, -1, 0, 2**32, 2**63, 40.0, 1e6, 2**1100]
    ),
)
_json_values = st.recursive(
    st.one_of(st.none(), st.booleans(), _numbers, st.text(max_size=8)),
    lambda inner: st.one_of(
        st.lists(inner, max_size=15), st.dictionaries(st.text(max_size=6), inner, max_size=3)
    ),
    max_leaves=20,
)
_json_text = st.one_of(
    _json_values.map(lambda v: json.dumps(v, allow_nan=True)),
    st.sampled_from(
        [
            "[" * 1500 + "]" * 1500,
            '"' + "x" * 5000 + '"',
            "9" * 4500,
            "[1e999]",
            "NaN",
            "-Infinity",
            "[0.1, 0.2, 0.3, 0.4]",
            "[0.1, 0.2]",
            "[100, 100]",
            "null",
        ]
    ),
)
_fields = st.sampled_from(
    ["seq", "gaze_px", "target_px", "obstacle_px", "angles", "counts", "hand", "target",
     "obstacle", "pulse", "device", "event", "extra"]
)  # fmt: skip
_payload_op = st.one_of(
    st.tuples(st.just("payload"), _where, _fields, _json_text),
    st.tuples(
        st.just("payload"),
        _where,
        st.none(),
        st.one_of(_json_text, st.text(max_size=40), st.just("")),
    ),
    st.tuples(st.just("drop_field"), _where, _fields),
)
_record_op = st.one_of(
    st.tuples(st.just("swap"), _where, _where),
    st.tuples(st.just("dup"), _where),
    st.tuples(st.just("drop"), _where, st.integers(1, 200)),
    st.tuples(st.just("drop_topic"), st.sampled_from(list(fmt.TOPICS))),
    st.tuples(
        st.just("time"),
        _where,
        st.one_of(st.integers(-(10**10), 10**10), st.sampled_from([-(2**64), 2**64, 10**12])),
    ),
    st.tuples(st.just("channel"), _where, st.integers(0, 12)),
    st.tuples(
        st.just("schema"),
        st.sampled_from([s.schema_name for s in fmt.TOPICS.values()]),
        st.sampled_from(["name", "encoding", "data"]),
        st.one_of(st.text(max_size=10), _json_text),
    ),
)
message_recipes = st.tuples(
    st.just("parts"),
    st.sampled_from(BASES),
    st.lists(st.one_of(_payload_op, _record_op), min_size=1, max_size=4),
)

_ids = st.one_of(
    st.text(max_size=12),
    st.sampled_from(
        ["../../x<script>", "S01/../../etc", "..", ".", "", "S01\x00", "a" * 200, "S 01",
         "<b>x</b>", "[x](javascript:alert(1))", "S01", "0", "1", "9999", "10000", "01", "-1",
         "1.5", "right", "left", "free", "obstacle", "reach-grasp-recording", "2"]
    ),
)  # fmt: skip
_meta_op = st.one_of(
    st.tuples(
        st.just("meta"),
        st.just(fmt.METADATA_RECORDING),
        st.sampled_from(
            [*fmt.REQUIRED_RECORDING_KEYS, "sync_t0_master_s", "sync_period_s", "joint_names",
             "glove_sensors", "hand_dof", "extra key"]
        ),
        st.one_of(st.none(), _ids, _json_text),
    ),
    st.tuples(
        st.just("meta_json"),
        st.sampled_from([fmt.METADATA_GLOVE, fmt.METADATA_CAMERA, fmt.METADATA_TRUTH]),
        st.one_of(_json_text, st.text(max_size=10)),
    ),
    st.tuples(
        st.just("meta"),
        st.sampled_from([fmt.METADATA_GLOVE, fmt.METADATA_CAMERA, fmt.METADATA_TRUTH]),
        st.just("json"),
        st.none(),
    ),
)  # fmt: skip
metadata_recipes = st.tuples(
    st.just("parts"), st.sampled_from(BASES), st.lists(_meta_op, min_size=1, max_size=3)
)


# ------------------------------------------------------------------------------- corpus
CORPUS: list[tuple[str, tuple]] = [
    # Found by this fuzz test run against the reader of main (545fba6), each a traceback there:
    (
        "ZstdError escaped: damaged zstd data in a chunk",
        (
            "bytes",
            "obstacle",
            [
                ("insert", 0.5199773632435213, "45153e3a94fd747b7fa0"),
                ("delete", 0.9551286107978966, 54),
            ],
        ),
    ),
    (
        "OverflowError escaped: a log_time of 2**64 - 1",
        (
            "parts",
            "obstacle",
            [
                ("time", 9.425814659785271e-63, -10000000000),
                ("time", 0.5743681262024533, 2**64),
                ("dup", 0.09376982929152512),
            ],
        ),
    ),
    (
        "ValueError escaped from json: an integer of 4500 digits",
        ("parts", "free", [("payload", 0.9803190586000261, None, "9" * 4500)]),
    ),
    # Written from the same families and also tracebacks on main:
    (
        "RecursionError escaped: JSON nested 1500 deep",
        ("parts", "free", [("payload", 0.3, None, "[" * 1500 + "]" * 1500)]),
    ),
    # Accepted as good by main, rejected now:
    (
        "seq over 2**64 became an object column",
        ("parts", "obstacle", [("payload", 0.7, "seq", str(2**70), "/stereo/points")]),
    ),
    (
        "the metadata trial '1.5'",
        ("parts", "free", [("meta", fmt.METADATA_RECORDING, "trial", "1.5")]),
    ),
    (
        "a hand 1e12 m away",
        ("parts", "free", [("payload", 0.4, "hand", "[1e12, 0, 0]", "/stereo/points")]),
    ),
    # Found by this fuzz test against this branch while it was written:
    (
        "KeyError escaped: a glove calibration without 'offset' and 'gain'",
        ("parts", "free", [("meta_json", fmt.METADATA_GLOVE, '{"x": 1}')]),
    ),
    # Paths through the bulk decoder that must defer to the per-message one:
    (
        "glove counts as floats",
        ("parts", "free", [("payload", 0.4, "counts", json.dumps([1000.5] * 14), "/glove")]),
    ),
    (
        "an obstacle [NaN, NaN, NaN] is not null",
        ("parts", "obstacle", [("payload", 0.5, "obstacle", "[NaN, NaN, NaN]", "/stereo/points")]),
    ),
    # Found against this branch when the corpus first ran: an OverflowError escaped.
    (
        "an integer too large for a float in a vector",
        (
            "parts",
            "free",
            [("payload", 0.6, "hand", json.dumps([2**1100, 0, 0]), "/stereo/points")],
        ),
    ),
]
"""Recipes that broke a reader once: run by every test run (``@example`` and
``test_fuzz_corpus``)."""


def _finite(x) -> bool:
    return not isinstance(x, float) or math.isfinite(x)
