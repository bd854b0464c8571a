"""Files generated from code stay in sync with it: the published schema, the store format and
CLI docs (regenerate with `python -m wayhome_prep.docgen`)."""

from __future__ import annotations

import json

from wayhome_prep import docgen
from wayhome_prep.store.schema import ARRAYS, SCHEMA_VERSION


def test_generated_files_are_current():
    stale = docgen.check()
    assert not stale, f"regenerate with `python -m wayhome_prep.docgen`: {stale}"


def test_published_schema_matches_the_module():
    doc = json.loads((docgen.ROOT / "schemas" / f"store-v{SCHEMA_VERSION}.json").read_text())
    assert [a["name"] for a in doc["arrays"]] == [a.name for a in ARRAYS]
    assert {a["name"]: a["dtype"] for a in doc["arrays"]} == {a.name: a.dtype for a in ARRAYS}
    assert len(doc["channel_names"]) == 27
