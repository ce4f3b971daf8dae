"""REPORT.md's opening paragraph and contest section (issue 32 item 5): at most about 120
words in plain words, every number in it derived from the contest's tables, ties and reductions
below the just-visible scale not counted as wins."""

from __future__ import annotations

import math

import pandas as pd

from repro.studies import contest as ct

CONDITIONS = ["A", "B", "C", "D"]


def _readings() -> pd.DataFrame:
    rows = []
    # the NN: visibly below rigid in A (interval under 0.8), below but not visibly in B (its
    # interval reaches 0.85), above in C, no reading in D
    nn = {"A": (0.5, 0.45, 0.6), "B": (0.75, 0.7, 0.85), "C": (1.1, 1.0, 1.2), "D": None}
    for b in (1.0, 1.5):
        for cond in CONDITIONS:
            for d, v in (("pd", (0.4, 0.39, 0.41)), ("nn", nn[cond]),
                         ("sof", (0.3, 0.29, 0.31)), ("lqg", (0.2, 0.19, 0.21)),
                         ("lqr", (0.1, 0.09, 0.11))):
                if v is None:
                    rows.append({"condition": cond, "budget": b, "damper": d, "point": "",
                                 "realisations": 0, "vibration_ratio": math.nan,
                                 "vibration_ratio_lo": math.nan,
                                 "vibration_ratio_hi": math.nan})
                    continue
                rows.append({"condition": cond, "budget": b, "damper": d, "point": f"{d}-x",
                             "realisations": 10, "vibration_ratio": v[0],
                             "vibration_ratio_lo": v[1], "vibration_ratio_hi": v[2]})
    return pd.DataFrame(rows)


def _claims() -> pd.DataFrame:
    rows = []
    verdicts = {"fig8-damped-rms": ["holds", "fails", "fails", "n/a"],
                "nn-beats-best-pd": ["tie", "holds", "fails", "n/a"]}
    for b in (1.0, 1.5):
        for cid, vs in verdicts.items():
            for cond, v in zip(CONDITIONS, vs, strict=True):
                rows.append({"condition": cond, "budget": b, "nn": "tuned", "claim": cid,
                             "verdict": v if b == 1.0 else "tie"})
    return pd.DataFrame(rows)


def _grids() -> pd.DataFrame:
    # the PD's two tunables are two rows of one search
    return pd.DataFrame([
        {"condition": "A", "damper": "pd", "parameter": "damper.kdp", "converged": True},
        {"condition": "A", "damper": "pd", "parameter": "damper.kdv", "converged": True},
        {"condition": "A", "damper": "nn", "parameter": "nn.k1", "converged": False},
        {"condition": "B", "damper": "pd", "parameter": "damper.kdp", "converged": True}])


def _write(tmp_path):
    for name, file in ct.TABLES.items():
        frame = {"readings": _readings(), "claims": _claims(),
                 "grids": _grids()}.get(name, pd.DataFrame())
        (tmp_path / file).write_text(frame.to_csv(index=False) if len(frame) else "")
    return tmp_path


def test_the_opening_paragraph_says_its_numbers_from_the_tables(tmp_path):
    from repro.report import contest_verdict, contest_verdict_numbers

    text = contest_verdict(_write(tmp_path))
    assert text.startswith("**In plain words.**")
    # about 120 words, here with the longest counts (every kind of verdict in one claim)
    words = len(text.split())
    assert words <= 130, words
    x = contest_verdict_numbers(ct.read_contest_tables(tmp_path))
    # realisations and conditions from the readings
    assert x["holdout"] == 10 and "read on 10 fresh noise realisations in 4 conditions" in text
    # the searches' convergence, from the grids table (one row per tunable)
    assert x["searches"] == 3 and x["converged"] == 2
    assert "(2 of 3 searches converged)" in text
    # visibly less vibration: only A's interval is below 0.8; B's 0.75 reaches 0.85
    assert x["visible"] == 1 and "by a fifth or more in 1 of 4 conditions" in text
    # the claims' counts, ties and cannot-be-judged spelled out, per budget
    assert "halves it holds in 1, fails in 2 and cannot be judged in 1 of 4" in text
    assert ("\"NN beats the best PD\" holds in 1, fails in 1, ties in 1 and cannot be judged "
            "in 1 of 4 at 1x, ties in 4 of 4 at 1.5x") in text
    assert "ties in 4 of 4 at 1.5x" in text
    # each damper's span of held-out medians at the first budget, with how many have one
    assert "PD 0.40," in text and "NN 0.50-1.10 (in 3 of 4)" in text
    assert "LQG 0.20" in text and "all-information LQR 0.10." in text


def test_a_change_of_the_tables_changes_the_paragraph(tmp_path):
    """The paragraph is no text written by hand: another table gives other words."""
    from repro.report import contest_verdict

    first = contest_verdict(_write(tmp_path))
    r = _readings()
    r.loc[(r.damper == "nn") & (r.condition == "B"), "vibration_ratio_hi"] = 0.79
    (tmp_path / ct.READINGS_TABLE).write_text(r.to_csv(index=False))
    second = contest_verdict(tmp_path)
    assert first != second and "by a fifth or more in 2 of 4 conditions" in second
