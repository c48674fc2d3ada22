"""``docs/recording-format.md`` is up to date with the code, and says what an implementer needs."""

from __future__ import annotations

import json
import re

import pytest

from recording import docgen
from recording.schemas import SCHEMAS, canonical_schema_bytes, schema_bytes, schema_sha256


def test_generated_section_is_up_to_date():
    text = docgen.DOC.read_text()
    assert docgen.generated() in text, "run `python -m recording.docgen` and commit the doc"


def test_doc_holds_every_schema_text_and_hash():
    text = docgen.DOC.read_text()
    blocks = re.findall(r"```json\n(.*?)\n```", text, flags=re.S)
    shown = {json.loads(b)["title"]: json.loads(b) for b in blocks}
    for name, schema in SCHEMAS.items():
        assert shown[name] == schema
        assert canonical_schema_bytes(json.dumps(shown[name]).encode()) == schema_bytes(name)
        assert schema_sha256(name) in text


@pytest.mark.parametrize(
    "answer",
    [
        "The trial id is the file name without `.mcap`",
        "Trials are numbered from 1 per subject and condition",
        "every other value as its JSON text",
        "counts on during blinks",
        "exact duplicate",
        "How many pulses",
        "Pulse 0 need not be in the recording",
        "Offset range",
        "Missing or late pulses",
        "`hand` is the palm centre",
        "Image positions move with the head",
        "Ground truth is not required",
        "Each should occur once per trial",
        "Fixation radius",
        "Motion onset",
        "Arm arrival",
        "Lag",
        "Your own data as CSV",
    ],
)
def test_doc_answers_the_implementers_questions(answer):
    assert answer in docgen.DOC.read_text()


def test_doc_names_no_module_that_does_not_exist():
    from pathlib import Path

    root = docgen.DOC.parent.parent
    for path in set(re.findall(r"`((?:[a-z_]+/)+[a-z_]+\.py)`", docgen.DOC.read_text())):
        assert (root / Path(path)).is_file(), path
