"""The paper's sentences the claims quote: a committed fixture, checked against the paper.

The claims files quote the paper verbatim. CI runs on clean clones that do not have the
paper's text, so the sentences the claims need are committed in ``fixtures/paper_quotes.txt``
(with their provenance: the text file they were copied from and its sha256). The claims are
checked against that fixture everywhere; the fixture is checked against the paper's text where
the text is found (``REPRO_PAPER_TEXT``, or ``../shared/paper/`` beside the repository, or
this project's shared folder). A missing fixture is an error, never a skip.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

FIXTURE = Path(__file__).parent / "fixtures" / "paper_quotes.txt"
PAPER_NAME = "000_3ed895351cba9a44.txt"
_REPO = Path(__file__).resolve().parent.parent


def norm(s: str) -> str:
    """LaTeX math and emphasis removed ($K_{dp}$ -> K_dp), whitespace collapsed, no space
    before punctuation."""
    s = " ".join(re.sub(r"[${}\\*]", "", s).split())
    return re.sub(r" ([,.;:])", r"\1", s)


def paper_path() -> Path | None:
    """The paper's text file, where it is found (None on a clean clone)."""
    candidates = [os.environ.get("REPRO_PAPER_TEXT"),
                  _REPO.parent / "shared" / "paper" / PAPER_NAME,
                  Path("/work/shared/paper") / PAPER_NAME]
    for c in candidates:
        if c and Path(c).is_file():
            return Path(c)
    return None


def fixture_sentences() -> list[str]:
    """The committed sentences (normalised), one per non-comment line."""
    if not FIXTURE.is_file():
        raise AssertionError(f"{FIXTURE} is missing: the paper's quoted sentences must be "
                             f"committed with the tests (see tests/paper_text.py)")
    lines = [line.strip() for line in FIXTURE.read_text().splitlines()]
    return [line for line in lines if line and not line.startswith("#")]


def quoted_text() -> str:
    """The fixture's sentences as one normalised text to search quotes in."""
    return "\n".join(fixture_sentences())


def claim_quote_parts(sentence: str) -> list[str]:
    """The verbatim parts of a claims.toml sentence: quote parts around " ... ", and the
    first 40 characters of a "(Caption: ...)"."""
    quote, _, caption = sentence.partition(" (Caption: ")
    return [norm(p) for p in quote.split(" ... ")] + ([norm(caption[:40])] if caption else [])
