"""The claims quote the paper verbatim: every quoted part is in the committed fixture of the
paper's sentences, and the fixture is in the paper's text wherever that text is found (see
tests/paper_text.py). Nothing here skips because a file is missing: a missing fixture fails."""

from __future__ import annotations

import hashlib
import re

import pytest
from paper_text import (
    FIXTURE,
    claim_quote_parts,
    fixture_sentences,
    norm,
    paper_path,
    quoted_text,
)

# The one place naming the claims' loader (re-point here if the package moves).
from repro.analysis.claims import load_claims


def test_claims_quote_the_papers_sentences():
    """Every claim of claims.toml, of every kind (runs and grid evidence)."""
    text = quoted_text()
    for c in load_claims():
        for part in claim_quote_parts(c.sentence):
            assert part and part in text, (c.id, part)


def test_grid_claims_are_quoted_too():
    claims = load_claims(evidence="grid")
    assert claims
    text = quoted_text()
    for c in claims:
        assert all(p in text for p in claim_quote_parts(c.sentence)), c.id


def test_a_misquote_is_caught():
    text = quoted_text()
    sentence = load_claims(evidence="runs")[0].sentence
    assert all(p in text for p in claim_quote_parts(sentence))
    wrong = sentence.replace("negligible", "significant")
    assert wrong != sentence and not all(p in text for p in claim_quote_parts(wrong))


def test_the_fixture_is_the_papers_text():
    """Every committed sentence is in the paper, and the fixture names the file it came from
    by its sha256. Where the paper's text is not available (a clean clone) only the fixture
    can be checked, and this test says so."""
    sentences = fixture_sentences()
    assert len(sentences) >= 10
    header = FIXTURE.read_text()
    recorded = re.search(r"sha256 ([0-9a-f]{64})", header)
    assert recorded, f"{FIXTURE}: no sha256 of the source text in its header"
    path = paper_path()
    if path is None:
        pytest.skip("the paper's text is not on this machine (set REPRO_PAPER_TEXT): only the "
                    "committed fixture is checked")
    paper = norm(path.read_text())
    for s in sentences:
        assert s in paper, f"{FIXTURE}: not in {path}: {s!r}"
    if hashlib.sha256(path.read_bytes()).hexdigest() != recorded.group(1):
        # a different rendering of the paper: the sentences above still had to be in it
        pytest.fail(f"{path} is not the text the fixture was copied from (sha256 differs); "
                    f"check the fixture and update its header")
