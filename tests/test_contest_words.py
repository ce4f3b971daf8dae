"""The contest's output for people (issue 34 item 7): a user's damper by its class (or its
``name``) and relative path, points by their parameters' symbols, the budget's own value, no
empty transfer header, the spread of a few plants as their range, and every damper of the
motions table in the motions figure's legend. Synthetic tables: nothing is simulated."""

from __future__ import annotations

import math
import textwrap

import numpy as np
import pandas as pd
import pytest

from repro.control import registry
from repro.studies import contest as ct
from repro.studies.contest.motions import robustness_lines, spread_text
from repro.studies.contest.search import parse_values, point_text, values_column
from repro.studies.contest.words import budget_text, shown_point


def _reading(cond: str, damper: str, b: float, values: str, point: str,
             rigid_error: float = 2.0e-3) -> dict:
    return {"condition": cond, "budget": b, "damper": damper, "point": point, "values": values,
            "member": "", "vibration_ratio": 0.5, "vibration_ratio_lo": 0.4,
            "vibration_ratio_hi": 0.6, "error_ratio": 0.9, "error_ratio_lo": 0.8,
            "error_ratio_hi": 1.0 * b - 0.01, "within_budget": True, "at_edge": False,
            "converged": True, "beats_bound": "", "rigid_error_rad": rigid_error,
            "rigid_vibration_m": 3.0e-4}


def _transfer(tuned_in: str, run_in: str) -> dict:
    return {"damper": "nn", "budget": 1.0, "tuned_in": tuned_in, "run_in": run_in,
            "point": "nn-k11000-k210", "values": "nn.k1=1000;nn.k2=10", "within_budget": True,
            "vibration_ratio": 0.7, "own_vibration_ratio": 0.5, "carries_over": False}


def _lines(readings: list[dict], transfer: list[dict]) -> list[str]:
    return ct.summary_lines(pd.DataFrame(readings), pd.DataFrame(transfer), pd.DataFrame())


def test_a_point_is_shown_by_its_parameters_symbols_not_its_run_label():
    values = {"nn.k1": 1000.0, "nn.k2": 10.0}
    assert values_column(values) == "nn.k1=1000;nn.k2=10"
    assert parse_values(values_column(values)) == values  # the table's cell read back
    assert point_text(values) == "eta K1=1000, eta K2=10"
    assert point_text("damper.kdp=4860;damper.kdv=0") == "K_dp=4860, K_dv=0"
    assert point_text({"lqr.rho": 48.6, "lqg.noise_ratio": 1.07}) == "rho=48.6, w_ratio=1.07"
    assert point_text({"damper_args.gain": 3.0}) == "gain=3"  # a user's keyword
    # no values (the NN's calibrated point): its run label
    assert shown_point({"values": "", "point": "nn"}) == "nn"
    line = next(x for x in _lines([_reading("c", "nn", 1.0, "nn.k1=1000;nn.k2=10",
                                            "nn-k11000-k210")], []) if x.startswith("  nn"))
    assert "at eta K1=1000, eta K2=10," in line and "nn-k11000-k210" not in line


def test_a_budget_line_says_the_budget_not_rigids_error():
    """1.5 x rigid's 2.00 mrad is a budget of 3.00 mrad; rigid's own error stays beside it."""
    assert budget_text(1.5, 2.0e-3).endswith("= 3.00 mrad")
    lines = _lines([_reading("c", "pd", b, "damper.kdp=100;damper.kdv=0", "kdp100-kdv0")
                    for b in (1.0, 1.5)], [])
    heads = [x for x in lines if x.startswith("[c]")]
    assert len(heads) == 2
    assert "1x rigid's" in heads[0] and "= 2.00 mrad (rigid:" in heads[0]
    assert "1.5x rigid's" in heads[1] and "= 3.00 mrad (rigid:" in heads[1]
    assert "2.00 mrad;" in heads[1]  # rigid's error, named as such
    assert budget_text(1.5, math.nan).endswith("= nan mrad")


def test_one_condition_prints_no_transfer_header():
    one = _lines([_reading("a", "nn", 1.0, "nn.k1=1000;nn.k2=10", "p")], [_transfer("a", "a")])
    assert not any(x.startswith("transfer") for x in one)
    two = _lines([_reading(c, "nn", 1.0, "nn.k1=1000;nn.k2=10", "p") for c in ("a", "b")],
                 [_transfer(s, r) for s in ("a", "b") for r in ("a", "b")])
    head = [i for i, x in enumerate(two) if x.startswith("transfer")]
    assert len(head) == 1
    moved = two[head[0] + 1:head[0] + 3]
    assert moved[0].startswith("  nn @ 1x tuned in a (eta K1=1000, eta K2=10), run in b")
    assert moved[1].startswith("  nn @ 1x tuned in b (eta K1=1000, eta K2=10), run in a")


def _robustness(ratios: list[float]) -> pd.DataFrame:
    return pd.DataFrame({"condition": "c", "plant": range(len(ratios)), "motion": "ZV",
                         "damper": "pd", "vibration_ratio": ratios,
                         "stable": [r == r for r in ratios]})


def test_a_few_plants_print_their_range_not_deciles():
    assert spread_text(pd.Series([0.5, 0.7])) == "min-max 0.50-0.70"
    (line,) = robustness_lines(_robustness([0.5, 0.7]))
    assert "median over plants 0.60 (min-max 0.50-0.70) over 2 perturbed plants" in line
    assert "p10" not in line
    (one,) = robustness_lines(_robustness([0.4]))
    assert "(min-max 0.40-0.40) over 1 perturbed plant," in one
    # ten plants: the 1st and 9th order statistics are the p10 and p90 (numpy's linear rule:
    # 0.1 + 0.9 (0.2 - 0.1) = 0.19 and 0.9 + 0.1 (1.0 - 0.9) = 0.91)
    ten = [0.1 * k for k in range(1, 11)]
    assert spread_text(pd.Series(ten)) == "p10-p90 0.19-0.91"
    assert np.isclose(np.quantile(ten, 0.1), 0.19)


_DAMPERS = '''
class Plain:
    """A damper with no name of its own."""

    def __init__(self, params, sample_time, sign_matrix, reference):
        pass

    def reset(self):
        pass

    def step(self, m, r):
        return [0.0] * 6

    def state(self):
        return {}


class Named(Plain):
    """A damper that says what it is."""

    name = "modal   damper\\n v2"
'''


def test_a_users_damper_is_named_by_its_class_or_name_and_relative_path(tmp_path,
                                                                         monkeypatch):
    folder = tmp_path / "mine"
    folder.mkdir()
    (folder / "mine_dampers.py").write_text(textwrap.dedent(_DAMPERS))
    plain = registry.resolve_damper_name("mine/mine_dampers.py:Plain", tmp_path)
    named = registry.resolve_damper_name("mine/mine_dampers.py:Named", tmp_path)
    assert plain.startswith(str(tmp_path.resolve()))  # the run's name stays absolute
    assert registry.display_name(plain, cwd=tmp_path) == "Plain (mine/mine_dampers.py)"
    # its name attribute on one line
    assert registry.display_name(named, cwd=tmp_path) == "modal damper v2 (mine/mine_dampers.py)"
    assert registry.display_name(plain, cwd=folder) == "Plain (mine_dampers.py)"
    monkeypatch.chdir(folder)
    assert registry.display_name(plain) == "Plain (mine_dampers.py)"  # the working folder's
    monkeypatch.syspath_prepend(str(folder))
    assert registry.display_name("mine_dampers:Named") == "modal damper v2 (mine_dampers)"
    assert registry.display_name("pd") == "pd" and registry.display_name("none") == "none"
    # a file gone: its class name still
    gone = f"{tmp_path / 'gone.py'}:Gone"
    assert registry.display_name(gone, cwd=tmp_path) == "Gone (gone.py)"


def _motions(lqg_inside: bool, lqg_in_first: bool) -> pd.DataFrame:
    rows = []
    for cond in ("A", "B"):
        for k, motion in enumerate(("as designed", "ZV")):
            for d, v in (("none", 1.0 - 0.3 * k), ("pd", 0.6 - 0.2 * k), ("lqg", 0.4 - 0.1 * k)):
                if d == "lqg" and cond == "A" and not lqg_in_first:
                    continue
                rows.append({"condition": cond, "motion": motion, "move_time_s": 2.0 + 0.2 * k,
                             "damper": d, "vibration_ratio": v,
                             "within_budget": d != "lqg" or lqg_inside})
    return pd.DataFrame(rows)


@pytest.mark.parametrize("lqg_inside, lqg_in_first", [(True, True), (False, True),
                                                      (True, False)],
                         ids=["within", "over-the-budget-everywhere", "absent-from-panel-1"])
def test_every_damper_of_the_motions_table_is_in_the_figures_legend(tmp_path, monkeypatch,
                                                                      lqg_inside, lqg_in_first):
    """The legend of contest_motions.png took its names from the first panel alone: a damper
    with no point there (no point within the first budget in that condition, so no motion
    runs) was drawn in the other panel but named nowhere, as the LQG was. Now every damper
    drawn in any panel is named once, its points filled or hollow (over the budget)."""
    from repro.figures import contest as fig

    seen = []

    def keep(figure, out_dir, name, formats):  # noqa: ANN001, ANN202
        seen.append([t.get_text() for lg in figure.legends for t in lg.get_texts()])
        return [tmp_path / f"{name}.png"]

    monkeypatch.setattr(fig, "save_figure", keep)
    fig.draw_motions(_motions(lqg_inside, lqg_in_first), tmp_path)
    (names,) = seen
    assert sorted(names) == sorted(["rigid-body control only", fig.STYLES["pd"][2],
                                    fig.STYLES["lqg"][2]])
